#!/bin/sh
# Installs what `vkmarch bench` needs for its GL fragment-shader peer
# (benches/gl_peer.py): Python 3 with moderngl, which renders through EGL on
# the machine's Mesa driver (llvmpipe without a GPU). Without it the bench
# still runs and reports the peer as unavailable.
set -e
if ! command -v python3 >/dev/null; then
    apt-get install -y python3 python3-pip
fi
python3 -c 'import moderngl' 2>/dev/null && exit 0
python3 -m pip install --user moderngl || python3 -m pip install --user --break-system-packages moderngl
python3 -c 'import moderngl; print("moderngl", moderngl.__version__)'
