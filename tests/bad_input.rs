//! Malformed input of every kind, run through the real binary: scene files
//! (TOML and JSON), user WGSL, command-line flags, output paths, EXRs given
//! to `inspect` and batch manifests. Every row must fail with a non-zero
//! exit, an error that names the file and line and the key, or the flag,
//! no panic, within a minute, and without leaving any file behind (no
//! output, no temporary). All rows run, and every failing one is reported
//! at the end. Only the rows about the device's buffer limits need Vulkan.

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// A row that takes longer than this has hung.
const ROW_TIMEOUT: Duration = Duration::from_secs(60);

const SPHERE: &str = "[object]\ntype = \"sphere\"\nradius = 1.0\n";

/// What a row needs beyond the binary.
#[derive(Clone, Copy, PartialEq)]
enum Needs {
    Nothing,
    /// A Vulkan device whose storage buffers hold at most this many bytes
    /// (the row asks for a tile larger than that).
    BufferLimitBelow(u64),
    /// A Vulkan device: the row renders.
    Vulkan,
}

struct Row {
    name: String,
    /// Written into the row's `in/` folder before it runs.
    files: Vec<(String, Vec<u8>)>,
    /// `{in}` and `{out}` stand for the row's input and output folders.
    args: Vec<String>,
    /// Each must appear in stderr (with `{in}` and `{out}` replaced).
    expect: Vec<String>,
    needs: Needs,
    /// Extra preparation in the row's folder (`in`, `out`).
    setup: Option<fn(&Path, &Path)>,
    env: Vec<(String, String)>,
}

fn row(name: &str, args: &[&str], expect: &[&str]) -> Row {
    Row {
        name: name.to_owned(),
        files: Vec::new(),
        args: args.iter().map(|a| (*a).to_owned()).collect(),
        expect: expect.iter().map(|e| (*e).to_owned()).collect(),
        needs: Needs::Nothing,
        setup: None,
        env: Vec::new(),
    }
}

impl Row {
    fn file(mut self, name: &str, bytes: impl Into<Vec<u8>>) -> Self {
        self.files.push((name.to_owned(), bytes.into()));
        self
    }

    fn needs(mut self, needs: Needs) -> Self {
        self.needs = needs;
        self
    }

    fn setup(mut self, setup: fn(&Path, &Path)) -> Self {
        self.setup = Some(setup);
        self
    }

    fn env(mut self, name: &str, value: &str) -> Self {
        self.env.push((name.to_owned(), value.to_owned()));
        self
    }
}

/// `check` of a scene file `scene.toml` holding `text`.
fn scene_row(name: &str, text: impl Into<Vec<u8>>, expect: &[&str]) -> Row {
    row(name, &["check", "{in}/scene.toml"], expect).file("scene.toml", text)
}

/// `check` of a JSON scene file `scene.json` holding `text`.
fn json_row(name: &str, text: impl Into<Vec<u8>>, expect: &[&str]) -> Row {
    row(name, &["check", "{in}/scene.json"], expect).file("scene.json", text)
}

/// `render` of a scene whose object is the user function `function` of
/// `shape.wgsl`, holding `wgsl`.
fn wgsl_row(name: &str, wgsl: &str, function: &str, expect: &[&str]) -> Row {
    let scene = format!(
        "version = 1\n[render]\nwidth = 8\nheight = 8\n[object]\ntype = \"wgsl\"\nfile = \"shape.wgsl\"\nfunction = \"{function}\"\n"
    );
    row(
        name,
        &["render", "{in}/scene.toml", "-o", "{out}/out.exr"],
        expect,
    )
    .file("scene.toml", scene)
    .file("shape.wgsl", wgsl)
}

/// `render` of a small valid scene with `flags`.
fn flag_row(name: &str, flags: &[&str], expect: &[&str]) -> Row {
    let mut args = vec!["render", "{in}/scene.toml", "-o", "{out}/out.exr"];
    args.extend_from_slice(flags);
    row(name, &args, expect).file("scene.toml", small_scene())
}

fn small_scene() -> String {
    format!("version = 1\n[render]\nwidth = 8\nheight = 8\n{SPHERE}")
}

/// `depth` nested nodes around a sphere, as inline tables: `open` starts
/// each node, `close` ends it.
fn nested(depth: usize, open: &str, close: &str) -> String {
    format!(
        "version = 1\nobject = {}{{ type = \"sphere\", radius = 1.0 }}{}\n",
        open.repeat(depth),
        close.repeat(depth)
    )
}

/// Bytes that look random but are the same every run.
fn garbage(len: usize) -> Vec<u8> {
    let mut state = 0x9e37_79b9_7f4a_7c15_u64;
    (0..len)
        .map(|_| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 24) as u8
        })
        .collect()
}

fn exr_seed() -> Vec<u8> {
    std::fs::read(common::repo_path(
        "fuzz/corpus/exr_inspect/flat-all-zips.exr",
    ))
    .unwrap()
}

/// The seed EXR with its windows claiming 100,000 x 100,000 pixels (and
/// the chunk count to match, so the header is consistent).
fn exr_claiming_ten_gigapixels() -> Vec<u8> {
    let mut bytes = exr_seed();
    let mut patch = |attribute: &[u8], value: &[u8]| {
        let at = bytes
            .windows(attribute.len())
            .position(|w| w == attribute)
            .unwrap()
            + attribute.len()
            + 4;
        bytes[at..at + value.len()].copy_from_slice(value);
    };
    let window: Vec<u8> = [0i32, 0, 99_999, 99_999]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    patch(b"dataWindow\0box2i\0", &window);
    patch(b"displayWindow\0box2i\0", &window);
    patch(b"chunkCount\0int\0", &100_000i32.to_le_bytes());
    bytes
}

fn rows() -> Vec<Row> {
    let mut rows = Vec::new();

    // ---- TOML scene files ----
    rows.push(scene_row(
        "scene/syntax: unclosed table header",
        "version = 1\n[object\ntype = \"sphere\"\n",
        &["scene.toml:2:8: unclosed table"],
    ));
    rows.push(scene_row(
        "scene/syntax: two equals signs",
        "version = 1\n[object]\ntype = \"sphere\"\nradius = = 1.0\n",
        &["scene.toml:4:10: extra `=`"],
    ));
    rows.push(scene_row(
        "scene/syntax: duplicate key",
        "version = 1\n[object]\ntype = \"sphere\"\nradius = 1.0\nradius = 2.0\n",
        &["scene.toml:5:1: duplicate key `radius`"],
    ));
    rows.push(scene_row(
        "scene/type: string for an integer",
        format!("version = 1\n[render]\nwidth = \"wide\"\n{SPHERE}"),
        &["scene.toml:3:9: render.width: invalid type: string \"wide\", expected u32"],
    ));
    rows.push(scene_row(
        "scene/type: array for a number in an object",
        "version = 1\n[object]\ntype = \"sphere\"\nradius = [1.0]\n",
        &["scene.toml:4:10: object.radius: invalid type: sequence, expected f32"],
    ));
    rows.push(scene_row(
        "scene/type: string in the second child",
        "version = 1\n[object]\ntype = \"union\"\n[[object.children]]\ntype = \"sphere\"\nradius = 1.0\n[[object.children]]\ntype = \"box\"\nsize = [1.0, \"x\", 1.0]\n",
        &["scene.toml:9:8: object.children.1.size: invalid type: string \"x\", expected f32"],
    ));
    rows.push(scene_row(
        "scene/type: fraction for an integer",
        format!("version = 1\n[render]\nmax_steps = 64.5\n{SPHERE}"),
        &["scene.toml:3:13: render.max_steps: invalid type: floating point `64.5`, expected u32"],
    ));
    rows.push(scene_row(
        "scene/type: vector of two for three",
        "version = 1\n[object]\ntype = \"sphere\"\nradius = 1.0\ncenter = [0.0, 0.0]\n",
        &["scene.toml:5:10: object.center: invalid length 2, expected an array of length 3"],
    ));
    rows.push(scene_row(
        "scene/type: table for a camera",
        format!("version = 1\ncamera = 5\n{SPHERE}"),
        &["scene.toml:2:10: camera: invalid type: integer `5`"],
    ));
    rows.push(scene_row(
        "scene/missing: a sphere without a radius",
        "version = 1\n[object]\ntype = \"sphere\"\n",
        &["scene.toml:2:1: object: missing field `radius`"],
    ));
    rows.push(scene_row(
        "scene/missing: no object",
        "version = 1\n[render]\nwidth = 8\n",
        &["scene.toml:1:1: missing field `object`"],
    ));
    rows.push(scene_row(
        "scene/unknown: misspelt key",
        "version = 1\n[object]\ntype = \"sphere\"\nradius = 1.0\ncentre = [0.0, 0.0, 0.0]\n",
        &[
            "scene.toml:5:1: object.centre: unknown field `centre`",
            "did you mean `center`?",
        ],
    ));
    rows.push(scene_row(
        "scene/unknown: node kind",
        "version = 1\n[object]\ntype = \"teapot\"\n",
        &["scene.toml:3:8: object.type: unknown variant `teapot`"],
    ));
    rows.push(scene_row(
        "scene/unknown: misspelt section",
        format!("version = 1\n[rendr]\nwidth = 8\n{SPHERE}"),
        &[
            "scene.toml:2:2: rendr: unknown field `rendr`",
            "did you mean `render`?",
        ],
    ));
    rows.push(scene_row(
        "scene/unknown: format version",
        format!("version = 2\n{SPHERE}"),
        &["scene.toml:1:11: version: scene format version 2 is not supported"],
    ));
    rows.push(scene_row(
        "scene/range: step budget",
        format!("version = 1\n[render]\nmax_steps = 1000000\n{SPHERE}"),
        &["scene.toml:3:13: render.max_steps: must be between 1 and 100000"],
    ));
    rows.push(scene_row(
        "scene/range: negative box size",
        "version = 1\n[object]\ntype = \"box\"\nsize = [1.0, -2.0, 1.0]\n",
        &["scene.toml:4:8: object.size: must all be finite numbers above 0"],
    ));
    rows.push(scene_row(
        "scene/range: field of view of 180 degrees",
        format!("version = 1\n[camera]\ntype = \"look-at\"\nposition = [0.0, 0.0, -5.0]\ntarget = [0.0, 0.0, 0.0]\nfov = 180.0\n{SPHERE}"),
        &["scene.toml:6:7: camera.fov", "between 0 and 180"],
    ));
    rows.push(scene_row(
        "scene/range: resolution over 2^31 pixels",
        format!("version = 1\n[render]\nwidth = 65536\nheight = 65536\n{SPHERE}"),
        &["scene.toml:3:9: render.width: 65536x65536 is 4294967296 pixels; at most 2147483648"],
    ));
    rows.push(scene_row(
        "scene/nan: radius",
        "version = 1\n[object]\ntype = \"sphere\"\nradius = nan\n",
        &["scene.toml:4:10: object.radius: must be a finite number above 0, got NaN"],
    ));
    rows.push(scene_row(
        "scene/inf: offset",
        "version = 1\n[object]\ntype = \"translate\"\noffset = [inf, 0.0, 0.0]\nchild = { type = \"sphere\", radius = 1.0 }\n",
        &["scene.toml:4:10: object.offset: must be finite"],
    ));
    rows.push(scene_row(
        "scene/nan: in an animated scene",
        "version = 1\n[object]\ntype = \"sphere\"\nradius = nan\n[[animate]]\npath = \"object.center\"\nkeys = [[0.0, [0.0, 0.0, 0.0]], [1.0, [1.0, 0.0, 0.0]]]\n",
        &["scene.toml:4:10: object.radius: must be a finite number"],
    ));
    rows.push(scene_row(
        "scene/huge: 1e39 in an f32",
        "version = 1\n[object]\ntype = \"sphere\"\nradius = 1e39\n",
        &["scene.toml:4:10: object.radius: must be a finite number above 0, got inf"],
    ));
    rows.push(scene_row(
        "scene/huge: 1e39 in a light's position",
        format!("version = 1\n[[lights]]\nposition = [0.0, 1e39, 0.0]\n{SPHERE}"),
        &["scene.toml:3:12: lights.0.position: must be finite"],
    ));
    rows.push(scene_row(
        "scene/huge: 1e400, past f64",
        "version = 1\n[object]\ntype = \"sphere\"\nradius = 1e400\n",
        &["scene.toml:4:10: object.radius: floating-point number overflowed"],
    ));
    rows.push(scene_row(
        "scene/huge: integer past u32",
        format!("version = 1\n[render]\nwidth = 4294967296\n{SPHERE}"),
        &["scene.toml:3:9: render.width: invalid value: integer `4294967296`, expected u32"],
    ));
    rows.push(scene_row(
        "scene/huge: integer past i64",
        format!("version = 1\n[render]\nheight = 99999999999999999999\n{SPHERE}"),
        &["scene.toml:3:10: render.height: invalid type: integer `99999999999999999999`"],
    ));
    rows.push(scene_row(
        "scene/range: negative integer",
        format!("version = 1\n[render]\nspp = -3\n{SPHERE}"),
        &["scene.toml:3:7: render.spp: invalid value: integer `-3`, expected u32"],
    ));
    rows.push(scene_row(
        "scene/deep: 10,000 nested unions",
        nested(10_000, "{ type = \"union\", children = [ ", " ] }"),
        &["scene.toml:2:", "the document nests too deeply"],
    ));
    rows.push(scene_row(
        "scene/deep: 70 nested roundings, past the tree's limit",
        nested(70, "{ type = \"round\", radius = 0.01, child = ", " }"),
        &[
            "scene.toml:2:",
            ": object.child.child.",
            "nests deeper than 64 levels",
        ],
    ));
    rows.push(scene_row(
        "scene/deep: 10,000 levels of dotted keys",
        format!(
            "version = 1\nobject{}.type = \"sphere\"\n",
            ".child".repeat(10_000)
        ),
        &["scene.toml:2:", "the document nests too deeply"],
    ));
    rows.push(scene_row(
        "scene/enormous: 100,000 smoothly blended objects",
        format!(
            "version = 1\n[object]\ntype = \"smooth-union\"\nradius = 0.1\n{}",
            "[[object.children]]\ntype = \"sphere\"\nradius = 1.0\n".repeat(100_000)
        ),
        &["scene.toml:2:1: object: the scene needs 100021 parameter slots of straight code; at most 4096"],
    ));
    // Error positions and suggestions cost one walk over the document, not
    // a try per key: 200,000 unknown keys (3 MB) once took 26 s to report
    // the first, against 0.5 s to check a valid file of their size. That
    // cost is held by counting deserializations in `scene::blame`'s unit
    // tests (none for this file), not by timing it here under a shared
    // machine's load.
    rows.push(scene_row(
        "scene/enormous: 200,000 unknown keys",
        format!(
            "version = 1\n{}{SPHERE}",
            (0..200_000)
                .map(|i| format!("key_{i:06} = 1\n"))
                .collect::<String>()
        ),
        &["scene.toml:2:1: key_000000: unknown field `key_000000`, expected one of `version`"],
    ));
    rows.push(scene_row(
        "scene/enormous: a file past 16 MiB",
        format!("version = 1\n{SPHERE}{}", "# padding\n".repeat(1_700_000)),
        &["scene.toml: cannot read the scene file: is larger than 16777216 bytes"],
    ));
    rows.push(
        row(
            "scene/enormous: /dev/zero, which never ends",
            &["check", "/dev/zero"],
            &["/dev/zero: cannot read the scene file: is larger than 16777216 bytes"],
        )
        .setup(|_, _| assert!(Path::new("/dev/zero").exists())),
    );
    rows.push(scene_row(
        "scene/encoding: invalid UTF-8",
        b"version = 1\n[object]\ntype = \"sph\xff\xfere\"\nradius = 1.0\n".to_vec(),
        &["scene.toml:3:12: the scene file is not valid UTF-8"],
    ));
    rows.push(scene_row(
        "scene/garbage: 4 KiB of binary noise",
        garbage(4096),
        &["scene.toml:1:", "the scene file is not valid UTF-8"],
    ));
    rows.push(scene_row(
        "scene/garbage: control characters",
        b"\x01\x02\x03version = 1\n".to_vec(),
        &["scene.toml:1:1:"],
    ));
    rows.push(scene_row(
        "scene/garbage: a NUL byte in a line",
        b"version = 1\n[object]\ntype = \"sphere\"\x00\nradius = 1.0\n".to_vec(),
        &["scene.toml:3:16:"],
    ));
    rows.push(scene_row(
        "scene/empty: no bytes",
        "",
        &["scene.toml:1:1: missing field `version`"],
    ));
    rows.push(row(
        "scene/path: no such file",
        &["check", "{in}/nope.toml"],
        &["nope.toml: cannot read the scene file: No such file or directory"],
    ));
    rows.push(row(
        "scene/path: a folder",
        &["check", "{in}"],
        &["in: cannot read the scene file: Is a directory"],
    ));

    // ---- JSON scene files ----
    rows.push(json_row(
        "json/syntax: trailing comma",
        "{\"version\": 1, \"object\": {\"type\": \"sphere\", \"radius\": 1.0,}}",
        &["scene.json:1:59: trailing comma"],
    ));
    rows.push(json_row(
        "json/type: string in a child",
        "{\"version\": 1, \"object\": {\"type\": \"union\", \"children\": [{\"type\": \"sphere\", \"radius\": \"big\"}]}}",
        &["scene.json:1:", "object.children.0.radius: invalid type: string \"big\", expected f32"],
    ));
    rows.push(json_row(
        "json/huge: integer past u32",
        "{\"version\": 1, \"render\": {\"width\": 4294967296}, \"object\": {\"type\": \"sphere\", \"radius\": 1.0}}",
        &["scene.json:1:", "render.width: invalid value: integer `4294967296`, expected u32"],
    ));
    rows.push(json_row(
        "json/unknown: misspelt key",
        "{\"version\": 1, \"object\": {\"type\": \"sphere\", \"radius\": 1.0, \"centre\": [0, 0, 0]}}",
        &["scene.json:1:", "object.centre: unknown field `centre`", "did you mean `center`?"],
    ));
    rows.push(json_row(
        "json/deep: 10,000 nested unions",
        format!(
            "{{\"version\": 1, \"object\": {}{{\"type\": \"sphere\", \"radius\": 1.0}}{}}}",
            "{\"type\": \"union\", \"children\": [".repeat(10_000),
            "]}".repeat(10_000)
        ),
        &[
            "scene.json:1:",
            "recursion limit exceeded; the document nests too deeply",
        ],
    ));
    rows.push(json_row(
        "json/empty: no bytes",
        "",
        &["scene.json:1:0: EOF while parsing a value"],
    ));

    // ---- user WGSL ----
    rows.push(wgsl_row(
        "wgsl/syntax: a stray operator",
        "fn shape(p: vec3<f32>) -> f32 {\n    let r = 1.0;\n    return length(p) - r +;\n}\n",
        "shape",
        &["shape.wgsl:3:27:"],
    ));
    rows.push(wgsl_row(
        "wgsl/entry: no such function",
        "fn shape(p: vec3<f32>) -> f32 { return length(p) - 1.0; }\n",
        "missing",
        &[
            "scene.toml:8:12: object.function: ",
            "shape.wgsl defines no function missing",
        ],
    ));
    rows.push(wgsl_row(
        "wgsl/signature: a 2D point",
        "fn shape(p: vec2<f32>) -> f32 { return length(p) - 1.0; }\n",
        "shape",
        &[
            "scene.toml:8:12: object.function: shape in ",
            "must have the signature fn shape(p: vec3<f32>) -> f32",
        ],
    ));
    rows.push(wgsl_row(
        "wgsl/signature: returns a vector",
        "fn shape(p: vec3<f32>) -> vec3<f32> { return p; }\n",
        "shape",
        &[
            "scene.toml:8:12: object.function: ",
            "must have the signature",
        ],
    ));
    rows.push(wgsl_row(
        "wgsl/reserved: a library prefix as the function",
        "fn sd_mine(p: vec3<f32>) -> f32 { return length(p) - 1.0; }\n",
        "sd_mine",
        &[
            "scene.toml:8:12: object.function: names starting with vkm_, sd_",
            "are reserved",
        ],
    ));
    rows.push(wgsl_row(
        "wgsl/reserved: redefines a library function",
        "fn sd_box(p: vec3<f32>, b: vec3<f32>) -> f32 { return length(p); }\nfn shape(p: vec3<f32>) -> f32 { return sd_box(p, vec3(1.0)); }\n",
        "shape",
        &["shape.wgsl:1:4: redefinition of `sd_box`"],
    ));
    rows.push(wgsl_row(
        "wgsl/reserved: a helper named like the kernel's march",
        "fn march(x: f32) -> f32 { return x; }\nfn shape(p: vec3<f32>) -> f32 { return march(length(p)) - 1.0; }\n",
        "shape",
        &["shape.wgsl:1:1: `march` is a name the kernel declares"],
    ));
    rows.push(wgsl_row(
        "wgsl/reserved: the generated scene_map",
        "fn scene_map(p: vec3<f32>) -> f32 { return length(p) - 1.0; }\n",
        "scene_map",
        &["shape.wgsl:1:1: `scene_map` is a name the kernel declares"],
    ));
    rows.push(wgsl_row(
        "wgsl/reserved: a struct named like the kernel's Ray",
        "struct Ray { o: vec3<f32> }\nfn shape(p: vec3<f32>) -> f32 { return length(p) - 1.0; }\n",
        "shape",
        &["shape.wgsl:1:1: `Ray` is a name the kernel declares"],
    ));
    rows.push(wgsl_row(
        "wgsl/binding: a storage buffer of its own",
        "@group(0) @binding(0) var<storage, read_write> junk: array<f32>;\nfn shape(p: vec3<f32>) -> f32 { junk[0] = 1.0; return length(p) - 1.0; }\n",
        "shape",
        &["shape.wgsl:1:23: `junk` is a var<storage>; a user file may only declare var<private> globals"],
    ));
    rows.push(wgsl_row(
        "wgsl/binding: workgroup memory",
        "var<workgroup> cache: array<f32, 100000>;\nfn shape(p: vec3<f32>) -> f32 { return length(p) - cache[0]; }\n",
        "shape",
        &["shape.wgsl:1:1: `cache` is a var<workgroup>"],
    ));
    rows.push(wgsl_row(
        "wgsl/entry: an entry point of its own",
        "@compute @workgroup_size(1) fn main() {}\nfn shape(p: vec3<f32>) -> f32 { return length(p) - 1.0; }\n",
        "shape",
        &["shape.wgsl: declares the entry point main"],
    ));
    // lavapipe ends an invocation's loops after 65535 iterations, so on it
    // the tile takes about a second rather than forever; either way it
    // times out (and a GPU's would be abandoned: tests/device_faults.rs).
    let mut spin = wgsl_row(
        "wgsl/loop: a function that never returns",
        &std::fs::read_to_string(common::repo_path("tests/data/spin.wgsl")).unwrap(),
        "spin_sdf",
        &[
            "did not finish tile 128x128+0+0 of 128x128 within 200ms",
            "--tile",
        ],
    )
    .needs(Needs::Vulkan);
    spin.args
        .extend(["--width", "128", "--height", "128", "--timeout", "0.2"].map(String::from));
    rows.push(spin);
    rows.push(wgsl_row(
        "wgsl/recursion: a function calling itself",
        "fn shape(p: vec3<f32>) -> f32 { return shape(p * 0.5); }\n",
        "shape",
        &["shape.wgsl:1:4: declaration of `shape` is recursive"],
    ));
    rows.push(
        row(
            "wgsl/path: no such file",
            &["render", "{in}/scene.toml", "-o", "{out}/out.exr"],
            &["scene.toml:7:8: object.file: cannot read ", "nope.wgsl: No such file or directory"],
        )
        .file(
            "scene.toml",
            "version = 1\n[render]\nwidth = 8\nheight = 8\n[object]\ntype = \"wgsl\"\nfile = \"nope.wgsl\"\nfunction = \"shape\"\n",
        ),
    );
    rows.push(
        wgsl_row(
            "wgsl/encoding: invalid UTF-8",
            "",
            "shape",
            &[
                "scene.toml:7:8: object.file: cannot read ",
                "shape.wgsl: stream did not contain valid UTF-8",
            ],
        )
        .file(
            "shape.wgsl",
            b"fn shape(p: vec3<f32>) -> f32 { return 1.0; } // \xff\n".to_vec(),
        ),
    );

    // ---- command-line flags ----
    rows.push(flag_row(
        "cli/conflict: --time with --frames",
        &["--time", "1", "--frames", "0..2"],
        &["--time: cannot be used with --frames"],
    ));
    rows.push(flag_row(
        "cli/conflict: --fps without --frames",
        &["--fps", "30"],
        &["--fps: only applies to a sequence"],
    ));
    rows.push(flag_row(
        "cli/conflict: --movie without --frames",
        &["--png", "{out}/f.png", "--movie", "{out}/m.mp4"],
        &["--movie: makes a movie of a sequence's frames; add --frames A..B"],
    ));
    // A sequence, so that the movie is what is wrong.
    let sequence_row = |name: &str, flags: &[&str], expect: &[&str]| {
        let mut args = vec![
            "render",
            "{in}/scene.toml",
            "-o",
            "{out}/o_#.exr",
            "--frames",
            "0..2",
        ];
        args.extend_from_slice(flags);
        row(name, &args, expect).file("scene.toml", small_scene())
    };
    rows.push(sequence_row(
        "cli/conflict: --movie without --png",
        &["--movie", "{out}/m.gif"],
        &["--movie: is made of the sequence's beauty PNGs; add --png OUT_####.png"],
    ));
    rows.push(sequence_row(
        "cli/conflict: --movie with --shard",
        &[
            "--png",
            "{out}/f_#.png",
            "--movie",
            "{out}/m.gif",
            "--shard",
            "0/2",
        ],
        &["--movie: needs every frame, and a shard renders some"],
    ));
    rows.push(sequence_row(
        "cli/value: --movie of another kind",
        &["--png", "{out}/f_#.png", "--movie", "{out}/m.avi"],
        &["--movie: ", "m.avi must end in .mp4 or .gif"],
    ));
    rows.push(flag_row(
        "cli/conflict: --spirv with --kernel",
        &["--spirv", "k.spv", "--kernel", "shaders/trace.wgsl"],
        &["--spirv: cannot be used with --kernel; give one kernel"],
    ));
    rows.push(flag_row(
        "cli/conflict: --shard-count without --shard auto",
        &["--shard", "0/2", "--shard-count", "2"],
        &["--shard-count: only applies to --shard auto"],
    ));
    rows.push(
        row(
            "cli/missing: no -o",
            &["render", "{in}/scene.toml"],
            &[
                "the following required arguments were not provided",
                "--output <OUT.exr>",
            ],
        )
        .file("scene.toml", small_scene()),
    );
    rows.push(row(
        "cli/missing: no scene",
        &["render", "-o", "{out}/out.exr"],
        &[
            "the following required arguments were not provided",
            "<SCENE>",
        ],
    ));
    rows.push(flag_row(
        "cli/unknown: a flag",
        &["--bogus"],
        &["unexpected argument '--bogus'"],
    ));
    rows.push(flag_row(
        "cli/unknown: an AOV",
        &["--aov", "steps,bogus"],
        &["--aov: unknown AOV \"bogus\""],
    ));
    rows.push(flag_row(
        "cli/unknown: a compression",
        &["--exr-compression", "lzma"],
        &["--exr-compression: unknown value \"lzma\"; expected one of"],
    ));
    rows.push(flag_row(
        "cli/unknown: a PNG view",
        &["--png-aov", "beuaty"],
        &["--png-aov: unknown view \"beuaty\"; the views are: steps, depth"],
    ));
    rows.push(flag_row(
        "cli/range: a heatmap range",
        &["--png-aov", "steps", "--heatmap-range", "0..-5"],
        &["--heatmap-range: \"0..-5\" is not auto or A..B"],
    ));
    rows.push(flag_row(
        "cli/conflict: a legend without views",
        &["--png-legend"],
        &["--png-legend writes the legends of the --png-aov views"],
    ));
    rows.push(flag_row(
        "cli/unknown: a half AOV",
        &["--half", "steps"],
        &["--half: steps is data and stays float32"],
    ));
    rows.push(flag_row(
        "cli/range: --width 0",
        &["--width", "0"],
        &["--width: must be between 1 and 65536"],
    ));
    rows.push(flag_row(
        "cli/range: --width past u32",
        &["--width", "99999999999"],
        &["'--width <WIDTH>'", "99999999999 is not in 0..=4294967295"],
    ));
    rows.push(flag_row(
        "cli/range: 65536x65536, past 2^31 pixels",
        &["--width", "65536", "--height", "65536"],
        &["--width: 65536x65536 is 4294967296 pixels; at most 2147483648"],
    ));
    rows.push(flag_row(
        "cli/range: --spp 5000",
        &["--spp", "5000"],
        &["--spp: must be between 1 and 1024"],
    ));
    rows.push(flag_row(
        "cli/range: --tile 0",
        &["--tile", "0"],
        &["--tile: must be at least 1 pixel"],
    ));
    rows.push(flag_row(
        "cli/range: --tile past u32",
        &["--tile", "4294967296x16"],
        &["--tile: expected WxH or N in whole pixels"],
    ));
    rows.push(flag_row(
        "cli/range: --timeout 1e300, past any Duration",
        &["--timeout", "1e300"],
        &["--timeout: 1e300 seconds is more than any wait can be"],
    ));
    rows.push(flag_row(
        "cli/range: --timeout nan",
        &["--timeout", "nan"],
        &["--timeout: must be a positive number of seconds"],
    ));
    rows.push(flag_row(
        "cli/range: --frames over 4 billion frames",
        &["--frames", "0..4294967295"],
        &["--frames: 0..4294967295 is 4294967295 frames; at most 100000"],
    ));
    rows.push(flag_row(
        "cli/range: --frames with no frames",
        &["--frames", "5..2"],
        &["--frames: 5..2 has no frames"],
    ));
    rows.push(flag_row(
        "cli/range: --shard past its count",
        &["--shard", "3/2"],
        &["--shard: index 3 is not below the shard count 2"],
    ));
    rows.push(
        flag_row(
            "cli/range: --shard auto, index past the count",
            &["--shard", "auto", "--shard-count", "2"],
            &["--shard: ", "JOB_COMPLETION_INDEX"],
        )
        .env("JOB_COMPLETION_INDEX", "5"),
    );
    rows.push(flag_row(
        "cli/range: --region outside the image",
        &["--region", "0,0,99999,4"],
        &["--region: 0,0,99999,4 is not a non-empty part of the 8x8 image"],
    ));
    rows.push(flag_row(
        "cli/range: --region backwards",
        &["--region", "5,5,2,2"],
        &["--region: X1 and Y1 must be greater than X0 and Y0"],
    ));
    rows.push(flag_row(
        "cli/impossible: a PNG view of 2^31 pixels",
        &[
            "--width",
            "65536",
            "--height",
            "32768",
            "--png-aov",
            "steps",
        ],
        &["--png-aov: needs the whole frame in memory, and 2147483648 pixels"],
    ));
    rows.push(flag_row(
        "cli/impossible: a contact sheet of 16384x16384",
        &[
            "--width",
            "16384",
            "--height",
            "16384",
            "--contact-sheet",
            "{out}/sheet.png",
        ],
        &["--contact-sheet: needs the whole frame in memory"],
    ));
    rows.push(
        flag_row(
            "cli/impossible: a 100x16384 tile of 9 AOV planes",
            &[
                "--width", "100", "--height", "65536", "--tile", "65536", "--aov", "beauty",
            ],
            &[
                "--tile",
                "a 100x16384 tile needs 235929600 bytes of AOV storage",
            ],
        )
        .needs(Needs::BufferLimitBelow(235_929_600)),
    );
    rows.push(
        flag_row(
            "cli/impossible: a 1024x1024 tile on a 128 MiB device",
            &[
                "--width", "1024", "--height", "1024", "--tile", "1024", "--aov", "beauty",
            ],
            &[
                "--tile",
                "a 1024x1024 tile needs 150994944 bytes of AOV storage",
            ],
        )
        .needs(Needs::BufferLimitBelow(150_994_944)),
    );
    rows.push(row(
        "cli/range: bench --runs 0",
        &["bench", "--runs", "0"],
        &["'--runs <RUNS>'", "0 is not in 1..=1000"],
    ));

    // ---- output paths ----
    // Missing folders are made (tests/cli.rs), but not through a file.
    rows.push(
        flag_row(
            "output/path: a folder that cannot be made (a file is in the way)",
            &["--stats", "{out}/file/no/such/stats.json"],
            &[
                "--stats: ",
                "/out/file/no/such: cannot create this folder: ",
                "/out/file is a file, not a folder",
            ],
        )
        .setup(|_, out| std::fs::write(out.join("file"), b"x").unwrap()),
    );
    rows.push(
        row(
            "output/path: -o in a file, not a folder",
            &["render", "{in}/scene.toml", "-o", "{out}/file/out.exr"],
            &[
                "-o/--output: ",
                "/out/file: cannot create this folder: ",
                "is a file, not a folder",
            ],
        )
        .file("scene.toml", small_scene())
        .setup(|_, out| std::fs::write(out.join("file"), b"x").unwrap()),
    );
    rows.push(
        row(
            "output/path: a folder even root cannot make (sysfs)",
            &["render", "{in}/scene.toml", "-o", "/sys/vkmarch-no/out.exr"],
            &["-o/--output: /sys/vkmarch-no: cannot create this folder: /sys is not writable"],
        )
        .file("scene.toml", small_scene())
        .setup(|_, _| assert!(std::fs::create_dir("/sys/vkmarch-probe").is_err())),
    );
    rows.push(
        row(
            "output/path: a folder as the file",
            &["render", "{in}/scene.toml", "-o", "{out}"],
            &["-o/--output: ", "out: is a folder, not a file"],
        )
        .file("scene.toml", small_scene()),
    );
    rows.push(
        row(
            "output/path: a trailing slash",
            &["render", "{in}/scene.toml", "-o", "{out}/out.exr/"],
            &["-o/--output: ", "out.exr/: ends with a path separator"],
        )
        .file("scene.toml", small_scene()),
    );
    rows.push(
        row(
            "output/path: a folder even root cannot write (sysfs)",
            &["render", "{in}/scene.toml", "-o", "/sys/vkmarch-out.exr"],
            &["-o/--output: /sys/vkmarch-out.exr: the folder /sys is not writable"],
        )
        .file("scene.toml", small_scene()),
    );
    rows.push(
        row(
            "output/path: a folder even root cannot write (procfs)",
            &[
                "render",
                "{in}/scene.toml",
                "-o",
                "/proc/vkmarch-out.exr",
                "--png",
                "{out}/out.png",
            ],
            &["-o/--output: /proc/vkmarch-out.exr: the folder /proc is not writable"],
        )
        .file("scene.toml", small_scene()),
    );
    rows.push(
        row(
            "output/path: a socket where the EXR goes",
            &["render", "{in}/scene.toml", "-o", "{out}/socket.exr"],
            &[
                "-o/--output: ",
                "socket.exr: exists and is not a regular file",
            ],
        )
        .file("scene.toml", small_scene())
        .setup(|_, out| {
            // Left bound (and leaked) so that the socket stays a socket.
            let listener = std::os::unix::net::UnixListener::bind(out.join("socket.exr")).unwrap();
            std::mem::forget(listener);
        }),
    );
    rows.push(
        row(
            "output/extension: an EXR named .png",
            &["render", "{in}/scene.toml", "-o", "{out}/out.png"],
            &[
                "-o/--output: ",
                "out.png must end in .exr: vkmarch writes OpenEXR there",
            ],
        )
        .file("scene.toml", small_scene()),
    );
    rows.push(flag_row(
        "output/extension: a PNG named .jpg",
        &["--png", "{out}/out.jpg"],
        &["--png: ", "out.jpg must end in .png"],
    ));
    rows.push(flag_row(
        "output/clash: one file for two outputs",
        &[
            "--png",
            "{out}/same.png",
            "--contact-sheet",
            "{out}/same.png",
        ],
        &[
            "--contact-sheet: ",
            "same.png is named as two different outputs (also by --png)",
        ],
    ));
    rows.push(
        row(
            "output/path: --emit-spirv into a missing folder",
            &[
                "check",
                "{in}/scene.toml",
                "--emit-spirv",
                "{out}/file/kernel.spv",
            ],
            &["--emit-spirv: ", "is a file, not a folder"],
        )
        .file("scene.toml", small_scene())
        .setup(|_, out| std::fs::write(out.join("file"), b"x").unwrap()),
    );

    // ---- EXR files for inspect ----
    rows.push(row(
        "inspect/path: no such file",
        &["inspect", "{in}/nope.exr"],
        &["nope.exr: not a readable EXR file: No such file or directory"],
    ));
    rows.push(
        row(
            "inspect/garbage: text",
            &["inspect", "{in}/text.exr"],
            &[
                "text.exr: not a readable EXR file",
                "file identifier missing",
            ],
        )
        .file("text.exr", "not an image\n"),
    );
    rows.push(
        row(
            "inspect/truncated: the first 600 bytes of an EXR",
            &["inspect", "{in}/cut.exr"],
            &["cut.exr: not a readable EXR file"],
        )
        .file("cut.exr", exr_seed()[..600].to_vec()),
    );
    rows.push(
        row(
            "inspect/garbage: binary noise after the magic number",
            &["inspect", "{in}/noise.exr"],
            &["noise.exr: not a readable EXR file"],
        )
        .file("noise.exr", {
            let mut bytes = vec![0x76, 0x2f, 0x31, 0x01, 2, 0, 0, 0];
            bytes.extend(garbage(2000));
            bytes
        }),
    );

    rows.push(
        row(
            "inspect/enormous: a header claiming 100,000 x 100,000 pixels",
            &["inspect", "{in}/huge.exr"],
            &["huge.exr: holds 370000000000 samples; inspect reads at most 1073741824"],
        )
        .file("huge.exr", exr_claiming_ten_gigapixels()),
    );

    rows.push(
        row(
            "inspect/enormous: a 4 KB file declaring 2.5 GB of samples (found by cargo fuzz)",
            &["inspect", "{in}/block.exr"],
            &["block.exr: declares 2558530560 bytes of samples, more than 4321 bytes can hold"],
        )
        .file(
            "block.exr",
            std::fs::read(common::repo_path(
                "fuzz/regressions/exr_inspect/zip-block-larger-than-file.exr",
            ))
            .unwrap(),
        ),
    );

    // ---- batch manifests ----
    rows.push(
        row(
            "batch/syntax: an unclosed string",
            &["batch", "{in}/jobs.toml"],
            &["jobs.toml:3: ", "string"],
        )
        .file(
            "jobs.toml",
            "[[job]]\nscene = \"a.toml\"\noutput = \"x.exr\n",
        ),
    );
    rows.push(
        row(
            "batch/range: a job's --width 0",
            &["batch", "{in}/jobs.toml"],
            &["jobs.toml:4: job 1 (bad): --width: must be between 1 and 65536"],
        )
        .file("scene.toml", small_scene())
        .file(
            "jobs.toml",
            "[[job]]\nname = \"bad\"\nscene = \"{in}/scene.toml\"\nwidth = 0\noutput = \"{out}/x.exr\"\n",
        ),
    );
    rows.push(row(
        "batch/enormous: /dev/zero as the manifest",
        &["batch", "/dev/zero"],
        &["cannot read the manifest /dev/zero: is larger than"],
    ));
    rows
}

/// Every path under `dir`, relative to it.
fn tree(dir: &Path) -> Vec<PathBuf> {
    let mut found = Vec::new();
    let mut pending = vec![dir.to_owned()];
    while let Some(folder) = pending.pop() {
        let Ok(entries) = std::fs::read_dir(&folder) else {
            continue;
        };
        for entry in entries.flatten() {
            let path = entry.path();
            found.push(path.strip_prefix(dir).unwrap().to_owned());
            if entry.file_type().is_ok_and(|t| t.is_dir()) {
                pending.push(path);
            }
        }
    }
    found.sort();
    found
}

/// Runs `args` with a time limit; `None` if it had to be killed.
fn run(args: &[String], env: &[(String, String)]) -> Option<std::process::Output> {
    let mut command = Command::new(env!("CARGO_BIN_EXE_vkmarch"));
    command
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    for name in [
        "RUST_BACKTRACE",
        "VKMARCH_VALIDATE",
        "SLURM_ARRAY_TASK_ID",
        "SLURM_ARRAY_TASK_MIN",
        "SLURM_ARRAY_TASK_COUNT",
        "SLURM_ARRAY_TASK_STEP",
        "JOB_COMPLETION_INDEX",
    ] {
        command.env_remove(name);
    }
    command.envs(env.iter().map(|(k, v)| (k, v)));
    let mut child = command.spawn().unwrap();
    // Drained on threads, so a chatty child cannot block on a full pipe.
    let mut stdout = child.stdout.take().unwrap();
    let mut stderr = child.stderr.take().unwrap();
    let out = std::thread::spawn(move || {
        let mut bytes = Vec::new();
        std::io::Read::read_to_end(&mut stdout, &mut bytes).unwrap();
        bytes
    });
    let err = std::thread::spawn(move || {
        let mut bytes = Vec::new();
        std::io::Read::read_to_end(&mut stderr, &mut bytes).unwrap();
        bytes
    });
    let started = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if started.elapsed() > ROW_TIMEOUT {
            let _ = child.kill();
            let _ = child.wait();
            return None;
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    Some(std::process::Output {
        status,
        stdout: out.join().unwrap(),
        stderr: err.join().unwrap(),
    })
}

/// The device's storage-buffer limit, if there is a device.
fn buffer_limit() -> Option<u64> {
    let session = common::session()?;
    Some(u64::from(
        session.renderer.device().info().max_storage_buffer_range,
    ))
}

#[test]
fn every_bad_input_fails_cleanly() {
    let rows = rows();
    let base = common::scratch_dir("bad-input");
    let mut limit: Option<Option<u64>> = None;
    let mut failures = Vec::new();
    let mut categories: BTreeMap<&str, usize> = BTreeMap::new();
    let mut skipped = Vec::new();
    let started = Instant::now();
    for (index, row) in rows.iter().enumerate() {
        if row.needs == Needs::Vulkan && !common::vulkan_available() {
            skipped.push(format!("{}: no Vulkan device", row.name));
            continue;
        }
        if let Needs::BufferLimitBelow(bytes) = row.needs {
            let limit = *limit.get_or_insert_with(buffer_limit);
            match limit {
                Some(limit) if limit < bytes => {}
                Some(limit) => {
                    skipped.push(format!(
                        "{}: the device's buffers hold {limit} bytes, so the tile fits",
                        row.name
                    ));
                    continue;
                }
                None => {
                    skipped.push(format!("{}: no Vulkan device", row.name));
                    continue;
                }
            }
        }
        *categories
            .entry(row.name.split('/').next().unwrap())
            .or_default() += 1;
        let dir = base.join(format!("row{index:03}"));
        let (input, output) = (dir.join("in"), dir.join("out"));
        std::fs::create_dir_all(&input).unwrap();
        std::fs::create_dir_all(&output).unwrap();
        let fill = |text: &str| {
            text.replace("{in}", input.to_str().unwrap())
                .replace("{out}", output.to_str().unwrap())
        };
        for (name, bytes) in &row.files {
            let bytes = match std::str::from_utf8(bytes) {
                // Manifests name the row's folders too.
                Ok(text) if name.ends_with("jobs.toml") => fill(text).into_bytes(),
                _ => bytes.clone(),
            };
            std::fs::write(input.join(name), bytes).unwrap();
        }
        if let Some(setup) = row.setup {
            setup(&input, &output);
        }
        let before = tree(&dir);
        let args: Vec<String> = row.args.iter().map(|a| fill(a)).collect();
        let row_started = Instant::now();
        let Some(result) = run(&args, &row.env) else {
            failures.push(format!(
                "{}: still running after {ROW_TIMEOUT:?}: {args:?}",
                row.name
            ));
            continue;
        };
        let stderr = String::from_utf8_lossy(&result.stderr);
        let mut problems = Vec::new();
        match result.status.code() {
            Some(0) => problems.push("exited 0".to_owned()),
            None => problems.push(format!("killed: {:?}", result.status)),
            Some(_) => {}
        }
        for expected in &row.expect {
            let expected = fill(expected);
            if !stderr.contains(&expected) {
                problems.push(format!("stderr lacks {expected:?}"));
            }
        }
        for banned in ["panicked", "RUST_BACKTRACE"] {
            if stderr.contains(banned) {
                problems.push(format!("stderr has {banned:?}"));
            }
        }
        let after = tree(&dir);
        let new: Vec<String> = after
            .iter()
            .filter(|p| !before.contains(p))
            .map(|p| p.display().to_string())
            .collect();
        if !new.is_empty() {
            problems.push(format!("left files behind: {new:?}"));
        }
        let leftovers: Vec<String> = after
            .iter()
            .filter_map(|p| p.file_name()?.to_str())
            .filter(|n| n.contains(".vkmarch-") && n.ends_with(".tmp"))
            .map(str::to_owned)
            .collect();
        if !leftovers.is_empty() {
            problems.push(format!("left temporaries: {leftovers:?}"));
        }
        if !problems.is_empty() {
            failures.push(format!(
                "{} ({:.1} s): {}\n    args: {args:?}\n    stderr: {}",
                row.name,
                row_started.elapsed().as_secs_f64(),
                problems.join("; "),
                stderr.trim_end().replace('\n', "\n            ")
            ));
        }
    }
    eprintln!(
        "{} rows in {:.1} s: {categories:?}",
        rows.len() - skipped.len(),
        started.elapsed().as_secs_f64()
    );
    for skip in &skipped {
        eprintln!("SKIPPED: {skip}");
    }
    assert!(
        failures.is_empty(),
        "{} of {} rows failed:\n{}",
        failures.len(),
        rows.len() - skipped.len(),
        failures.join("\n")
    );
    assert!(
        rows.len() - skipped.len() >= 45,
        "too few rows ran: {categories:?}"
    );
    let _ = std::fs::remove_dir_all(&base);
}
