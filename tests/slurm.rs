//! A real one-node Slurm cluster running the production job array
//! `deploy/slurm/render-array.sbatch`: the test (as root) writes a munge
//! key and a `slurm.conf` into a scratch folder, starts `munged`,
//! `slurmctld` and `slurmd` on private sockets, ports and state folders,
//! submits the script with `sbatch` and waits by polling `squeue` (no
//! accounting database). The array's frames must equal a single-process
//! render byte for byte; then one task is stopped mid-frame with
//! `scancel --batch --signal=TERM`, which leaves only whole frames, and a
//! resubmission (`--skip-existing`) completes the set, again byte for byte
//! one run's. The daemons are stopped when the test ends, pass or fail.
//! `.ci/run` installs Debian's `slurm-wlm` and `munge`; without them (or
//! without root) the test fails under `CI=true` and is skipped loudly
//! elsewhere.

mod common;

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::net::TcpListener;
use std::os::unix::fs::PermissionsExt as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// The programs the cluster needs: the munge daemon, Slurm's two daemons
/// and the clients the test calls.
const TOOLS: [&str; 8] = [
    "munged",
    "slurmctld",
    "slurmd",
    "sbatch",
    "squeue",
    "sinfo",
    "scancel",
    "scontrol",
];

/// Longest a client command (`sbatch`, `squeue`, ...) may take.
const CLIENT_TIMEOUT: Duration = Duration::from_secs(20);
/// Longest the daemons may take to bring the node up.
const START_TIMEOUT: Duration = Duration::from_secs(30);
/// Longest a job array may take (each takes a few seconds here).
const JOB_TIMEOUT: Duration = Duration::from_secs(60);

/// The path of `name` on `PATH` or in the sbin folders (Debian puts the
/// daemons in /usr/sbin, which a non-login root shell may lack).
fn find_tool(name: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH").unwrap_or_default();
    std::env::split_paths(&path)
        .chain(["/usr/sbin", "/sbin", "/usr/local/sbin"].map(PathBuf::from))
        .map(|dir| dir.join(name))
        .find(|candidate| {
            candidate
                .metadata()
                .is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
        })
}

/// Every tool's path, or `None` (skipped loudly; under `CI=true` a failure
/// naming what is missing).
fn slurm_tools() -> Option<BTreeMap<&'static str, PathBuf>> {
    let found: BTreeMap<&str, Option<PathBuf>> =
        TOOLS.iter().map(|&name| (name, find_tool(name))).collect();
    let missing: Vec<&str> = found
        .iter()
        .filter(|(_, path)| path.is_none())
        .map(|(&name, _)| name)
        .collect();
    let reason = if !missing.is_empty() {
        format!(
            "{} not installed (Debian: apt-get install slurm-wlm munge)",
            missing.join(", ")
        )
    } else if !is_root() {
        "the test cluster's daemons run as root, and this is not root".to_owned()
    } else {
        return Some(
            found
                .into_iter()
                .map(|(name, path)| (name, path.unwrap()))
                .collect(),
        );
    };
    assert!(!common::in_ci(), "CI=true but {reason}");
    eprintln!("SKIPPED: {reason}");
    None
}

fn is_root() -> bool {
    std::fs::read_to_string("/proc/self/status").is_ok_and(|status| {
        status
            .lines()
            .any(|l| l.starts_with("Uid:") && l.split_whitespace().nth(1) == Some("0"))
    })
}

/// Removes the variables of an enclosing Slurm job (and `sbatch`'s and
/// `squeue`'s option variables) so that only this cluster's settings count.
fn clean_env(command: &mut Command) -> &mut Command {
    for (name, _) in std::env::vars_os() {
        let name = name.to_string_lossy();
        if ["SLURM_", "SBATCH_", "SQUEUE_", "SINFO_", "SCANCEL_"]
            .iter()
            .any(|prefix| name.starts_with(prefix))
            || name == "JOB_COMPLETION_INDEX"
            || name == "VKMARCH_VALIDATE"
        {
            command.env_remove(&*name);
        }
    }
    command
}

/// Runs `command`, killing it past `limit`; its output, or why none.
fn output_within(command: &mut Command, limit: Duration) -> Result<Output, String> {
    let mut child = command
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|err| format!("{command:?}: {err}"))?;
    let started = Instant::now();
    while child.try_wait().map_err(|err| err.to_string())?.is_none() {
        if started.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            return Err(format!("{command:?} took more than {limit:?}"));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.wait_with_output().map_err(|err| err.to_string())
}

/// A port nobody listens on now (the kernel's pick), for the daemons.
fn free_ports() -> (u16, u16) {
    let a = TcpListener::bind("127.0.0.1:0").unwrap();
    let b = TcpListener::bind("127.0.0.1:0").unwrap();
    (
        a.local_addr().unwrap().port(),
        b.local_addr().unwrap().port(),
    )
}

/// The last `lines` lines of `path`, or why there are none.
fn tail(path: &Path, lines: usize) -> String {
    match std::fs::read(path) {
        Ok(bytes) => {
            let text = String::from_utf8_lossy(&bytes);
            let all: Vec<&str> = text.lines().collect();
            all[all.len().saturating_sub(lines)..].join("\n")
        }
        Err(err) => format!("({err})"),
    }
}

/// A private one-node cluster in a scratch folder; dropping it cancels its
/// jobs and stops its daemons.
struct Cluster {
    dir: PathBuf,
    conf: PathBuf,
    tools: BTreeMap<&'static str, PathBuf>,
    /// The daemons, in the order they were started.
    daemons: Vec<(&'static str, Child)>,
    node: String,
}

impl Cluster {
    fn start(dir: &Path, tools: BTreeMap<&'static str, PathBuf>) -> Cluster {
        // munged refuses a socket whose folders others cannot search, and
        // a key that others can read.
        for sub in ["", "run", "log", "state", "spool"] {
            let folder = dir.join(sub);
            std::fs::create_dir_all(&folder).unwrap();
            std::fs::set_permissions(&folder, std::fs::Permissions::from_mode(0o755)).unwrap();
        }
        let key = dir.join("munge.key");
        let mut bytes = vec![0u8; 1024];
        use std::io::Read as _;
        std::fs::File::open("/dev/urandom")
            .unwrap()
            .read_exact(&mut bytes)
            .unwrap();
        std::fs::write(&key, &bytes).unwrap();
        std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o400)).unwrap();

        let node = std::fs::read_to_string("/proc/sys/kernel/hostname")
            .unwrap()
            .trim()
            .split('.')
            .next()
            .unwrap()
            .to_owned();
        let mut cluster = Cluster {
            dir: dir.to_owned(),
            conf: dir.join("slurm.conf"),
            tools,
            daemons: Vec::new(),
            node,
        };
        let socket = dir.join("run/munge.socket");
        let mut munged = cluster.tool("munged");
        munged
            .arg("--foreground")
            .arg(format!("--key-file={}", key.display()))
            .arg(format!("--socket={}", socket.display()))
            .arg(format!(
                "--pid-file={}",
                dir.join("run/munged.pid").display()
            ))
            .arg(format!(
                "--seed-file={}",
                dir.join("run/munged.seed").display()
            ))
            .arg(format!(
                "--log-file={}",
                dir.join("log/munged.log").display()
            ));
        cluster.spawn("munged", munged);

        // The node as slurmd sees it (CPUs, sockets, cores, threads,
        // memory): a node configured with more than it has is drained.
        let hardware = cluster.client("slurmd", &["-C"]);
        let node_line = hardware
            .lines()
            .find(|l| l.starts_with("NodeName="))
            .unwrap_or_else(|| panic!("slurmd -C printed no NodeName= line:\n{hardware}"))
            .to_owned();
        let (controller_port, node_port) = free_ports();
        let d = dir.display();
        let conf = format!(
            "# A private one-node cluster for tests/slurm.rs.\n\
             ClusterName=vkmarchtest\n\
             SlurmctldHost={node}(127.0.0.1)\n\
             SlurmctldPort={controller_port}\n\
             SlurmdPort={node_port}\n\
             SlurmUser=root\n\
             SlurmdUser=root\n\
             AuthType=auth/munge\n\
             CredType=cred/munge\n\
             AuthInfo=socket={socket}\n\
             StateSaveLocation={d}/state\n\
             SlurmdSpoolDir={d}/spool\n\
             SlurmctldPidFile={d}/run/slurmctld.pid\n\
             SlurmdPidFile={d}/run/slurmd.pid\n\
             SlurmctldLogFile={d}/log/slurmctld.log\n\
             SlurmdLogFile={d}/log/slurmd.log\n\
             PlugStackConfig={d}/plugstack.conf\n\
             # No cgroups: processes are tracked by their parents, tasks are\n\
             # not confined.\n\
             ProctrackType=proctrack/linuxproc\n\
             TaskPlugin=task/none\n\
             JobAcctGatherType=jobacct_gather/none\n\
             AccountingStorageType=accounting_storage/none\n\
             JobCompType=jobcomp/none\n\
             SelectType=select/cons_tres\n\
             SelectTypeParameters=CR_Core\n\
             SchedulerType=sched/builtin\n\
             MpiDefault=none\n\
             MailProg=/bin/true\n\
             ReturnToService=2\n\
             {node_line} NodeAddr=127.0.0.1 State=UNKNOWN\n\
             PartitionName=test Nodes={node} Default=YES MaxTime=INFINITE State=UP\n",
            node = cluster.node,
            socket = socket.display(),
        );
        std::fs::write(&cluster.conf, conf).unwrap();
        std::fs::write(dir.join("plugstack.conf"), "").unwrap();
        cluster.wait_for("munged's socket", START_TIMEOUT, |_| socket.exists());

        let mut slurmctld = cluster.tool("slurmctld");
        slurmctld.arg("-D");
        cluster.spawn("slurmctld", slurmctld);
        let mut slurmd = cluster.tool("slurmd");
        slurmd.args(["-D", "-N", &cluster.node.clone()]);
        cluster.spawn("slurmd", slurmd);
        let node = cluster.node.clone();
        cluster.wait_for("the node to be idle in sinfo", START_TIMEOUT, |cluster| {
            cluster
                .try_client("sinfo", &["-h", "-n", &node, "-o", "%t"])
                .is_ok_and(|state| state.trim() == "idle")
        });
        cluster
    }

    /// `name` with this cluster's configuration and a clean environment.
    fn tool(&self, name: &str) -> Command {
        let mut command = Command::new(&self.tools[name]);
        clean_env(&mut command).env("SLURM_CONF", &self.conf);
        command
    }

    fn spawn(&mut self, name: &'static str, mut command: Command) {
        let log = std::fs::File::create(self.dir.join(format!("log/{name}.out"))).unwrap();
        let child = command
            .stdin(Stdio::null())
            .stdout(log.try_clone().unwrap())
            .stderr(log)
            .spawn()
            .unwrap_or_else(|err| panic!("{name} does not start: {err}"));
        self.daemons.push((name, child));
    }

    /// A client command's stdout, or its error (with stderr).
    fn try_client(&self, name: &str, args: &[&str]) -> Result<String, String> {
        let mut command = self.tool(name);
        command.args(args);
        let output = output_within(&mut command, CLIENT_TIMEOUT)?;
        if output.status.success() {
            Ok(String::from_utf8_lossy(&output.stdout).into_owned())
        } else {
            Err(format!(
                "{name} {args:?}: {}: {}{}",
                output.status,
                String::from_utf8_lossy(&output.stdout),
                String::from_utf8_lossy(&output.stderr)
            ))
        }
    }

    /// A client command's stdout; it must succeed.
    fn client(&self, name: &str, args: &[&str]) -> String {
        self.try_client(name, args)
            .unwrap_or_else(|err| self.fail(&err))
    }

    /// Fails the test with `message` and the end of every log: the
    /// daemons' and the jobs'.
    fn fail(&self, message: &str) -> ! {
        let mut text = format!("{message}\n");
        let mut logs: Vec<PathBuf> = std::fs::read_dir(self.dir.join("log"))
            .into_iter()
            .flatten()
            .flatten()
            .map(|e| e.path())
            .collect();
        logs.extend(
            std::fs::read_dir(self.dir.join("work"))
                .into_iter()
                .flatten()
                .flatten()
                .map(|e| e.path())
                .filter(|p| p.extension().is_some_and(|e| e == "log")),
        );
        logs.sort();
        for log in logs {
            let _ = write!(text, "\n--- {} (end)\n{}\n", log.display(), tail(&log, 25));
        }
        for (name, child) in &self.daemons {
            let _ = writeln!(text, "{name}: pid {}", child.id());
        }
        panic!("{text}");
    }

    /// Polls `done` every 50 ms until it holds; past `limit` the test fails
    /// saying what it waited for.
    fn wait_for(&mut self, what: &str, limit: Duration, mut done: impl FnMut(&Cluster) -> bool) {
        let started = Instant::now();
        while !done(self) {
            let exited = self.daemons.iter_mut().find_map(|(name, child)| {
                let status = child.try_wait().ok()??;
                Some(format!("{name} exited ({status}) while waiting for {what}"))
            });
            if let Some(message) = exited {
                self.fail(&message);
            }
            if started.elapsed() > limit {
                self.fail(&format!("waited {limit:?} for {what}"));
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// Submits the production script as an array of `tasks` tasks
    /// rendering `frames` of `scene` into `out`; the job id.
    fn submit(&self, scene: &Path, out: &Path, frames: &str, tasks: u32) -> String {
        let work = self.dir.join("work");
        std::fs::create_dir_all(&work).unwrap();
        let binary_dir = Path::new(env!("CARGO_BIN_EXE_vkmarch")).parent().unwrap();
        let path = std::env::join_paths(std::iter::once(binary_dir.to_owned()).chain(
            std::env::split_paths(&std::env::var_os("PATH").unwrap_or_default()),
        ))
        .unwrap();
        let mut command = self.tool("sbatch");
        command
            // `--export=ALL` hands the submitting environment to the job:
            // this build's vkmarch first on PATH, validation on.
            .env("PATH", path)
            .env("VKMARCH_VALIDATE", "true")
            .arg("--parsable")
            .arg(format!("--array=0-{}", tasks - 1))
            // The script asks for 4 CPUs and a GPU per task; this node has
            // its own cores and lavapipe, which Slurm does not count as a GPU.
            .args(["--cpus-per-task=1", "--gpus-per-task=0"])
            .arg(format!("--chdir={}", work.display()))
            .arg(format!(
                "--export=ALL,SCENE={},OUT={},FRAMES={frames}",
                scene.display(),
                out.display()
            ))
            .arg(common::repo_path("deploy/slurm/render-array.sbatch"));
        let output = output_within(&mut command, CLIENT_TIMEOUT).unwrap_or_else(|e| self.fail(&e));
        let stdout = String::from_utf8_lossy(&output.stdout);
        if !output.status.success() {
            self.fail(&format!(
                "sbatch failed ({}): {stdout}{}",
                output.status,
                String::from_utf8_lossy(&output.stderr)
            ));
        }
        let id = stdout.trim().split(';').next().unwrap().to_owned();
        if id.is_empty() || !id.bytes().all(|b| b.is_ascii_digit()) {
            self.fail(&format!("sbatch --parsable printed {stdout:?}"));
        }
        id
    }

    /// Waits until `squeue` no longer lists any task of `job`.
    fn wait_done(&mut self, job: &str) {
        let started = Instant::now();
        loop {
            let last = match self.try_client("squeue", &["-h", "-j", job, "-o", "%i %T %r"]) {
                Ok(listing) if listing.trim().is_empty() => return,
                Ok(listing) => listing,
                Err(err) => self.fail(&err),
            };
            if started.elapsed() > JOB_TIMEOUT {
                self.fail(&format!(
                    "job {job} still queued or running after {JOB_TIMEOUT:?}:\n{last}"
                ));
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    /// Each array task of `job` (finished jobs stay in `scontrol` for
    /// MinJobAge, 300 s): its state and exit code.
    fn tasks(&self, job: &str) -> BTreeMap<u32, (String, String)> {
        let listing = self.client("scontrol", &["-o", "show", "job", job]);
        listing
            .lines()
            .filter(|l| !l.trim().is_empty())
            .map(|line| {
                let field = |key: &str| {
                    line.split_whitespace()
                        .find_map(|w| w.strip_prefix(key))
                        .unwrap_or_else(|| self.fail(&format!("no {key} in {line}")))
                        .to_owned()
                };
                (
                    field("ArrayTaskId=").parse().unwrap(),
                    (field("JobState="), field("ExitCode=")),
                )
            })
            .collect()
    }

    /// The log of task `task` of `job`, as the script's `--output` names it.
    fn task_log(&self, job: &str, task: u32) -> String {
        let path = self.dir.join(format!("work/vkmarch-{job}_{task}.log"));
        std::fs::read_to_string(&path)
            .unwrap_or_else(|err| self.fail(&format!("{}: {err}", path.display())))
    }

    /// Fails unless every task of `job` finished with exit code 0 and
    /// without a word from the validation layer.
    fn assert_all_completed(&self, job: &str, tasks: u32) {
        let states = self.tasks(job);
        let expected: BTreeMap<u32, (String, String)> = (0..tasks)
            .map(|t| (t, ("COMPLETED".to_owned(), "0:0".to_owned())))
            .collect();
        if states != expected {
            self.fail(&format!(
                "job {job}: tasks {states:?}, expected {expected:?}"
            ));
        }
        for task in 0..tasks {
            self.assert_quiet_validation(job, task);
        }
    }

    fn assert_quiet_validation(&self, job: &str, task: u32) {
        let log = self.task_log(job, task);
        if log.contains("vulkan warning")
            || log.contains("vulkan error")
            || log.contains("panicked")
        {
            self.fail(&format!("task {job}_{task}: {log}"));
        }
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        // Jobs first (a failed test may leave some running), then the
        // daemons, newest first: TERM, and KILL past 5 s.
        if self.daemons.len() == 3 {
            let _ = self.try_client("scancel", &["--quiet", "--user=root"]);
            let started = Instant::now();
            while started.elapsed() < Duration::from_secs(10)
                && self
                    .try_client("squeue", &["-h", "-o", "%i"])
                    .is_ok_and(|l| !l.trim().is_empty())
            {
                std::thread::sleep(Duration::from_millis(100));
            }
        }
        while let Some((name, mut child)) = self.daemons.pop() {
            let _ = Command::new("kill")
                .args(["-TERM", &child.id().to_string()])
                .status();
            let started = Instant::now();
            while child.try_wait().is_ok_and(|s| s.is_none()) {
                if started.elapsed() > Duration::from_secs(5) {
                    eprintln!("{name} ignored SIGTERM for 5 s: killed");
                    let _ = child.kill();
                    let _ = child.wait();
                    break;
                }
                std::thread::sleep(Duration::from_millis(20));
            }
        }
    }
}

/// `examples/orbit.toml` at `width` x `height` with `spp` samples, written
/// to `path` (the script takes a scene, not a size).
fn orbit_scene(path: &Path, width: u32, height: u32, spp: u32) {
    let text = std::fs::read_to_string(common::repo_path("examples/orbit.toml")).unwrap();
    let original = "[render]\nwidth = 480\nheight = 360\n";
    assert!(
        text.contains(original),
        "examples/orbit.toml changed its [render] table"
    );
    let text = text.replacen(
        original,
        &format!("[render]\nwidth = {width}\nheight = {height}\nspp = {spp}\n"),
        1,
    );
    std::fs::write(path, text).unwrap();
}

/// The script's render in one process: `frames` of `scene` into `out`.
fn render_in_one_process(scene: &Path, out: &Path, frames: &str) {
    std::fs::create_dir_all(out).unwrap();
    let args = [
        "--validate".to_owned(),
        "render".to_owned(),
        scene.display().to_string(),
        "--frames".to_owned(),
        frames.to_owned(),
        "-o".to_owned(),
        out.join("frame_####.exr").display().to_string(),
        "--png".to_owned(),
        out.join("frame_####.png").display().to_string(),
    ];
    let mut command = Command::new(env!("CARGO_BIN_EXE_vkmarch"));
    clean_env(&mut command).args(&args);
    let output = output_within(&mut command, JOB_TIMEOUT).unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{args:?}: {stderr}");
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    common::assert_no_validation_messages(&refs, &output);
}

fn frame_names(frames: impl IntoIterator<Item = u32>) -> Vec<String> {
    let mut names: Vec<String> = frames
        .into_iter()
        .flat_map(|f| [format!("frame_{f:04}.exr"), format!("frame_{f:04}.png")])
        .collect();
    names.sort();
    names
}

/// Every file in `dir` (which must hold exactly `names`) equals its
/// namesake in `reference`, byte for byte.
fn assert_same_files(cluster: &Cluster, dir: &Path, reference: &Path, names: &[String]) {
    let present = common::files_in(dir);
    if present != names {
        cluster.fail(&format!(
            "{} holds {present:?}, expected {names:?}",
            dir.display()
        ));
    }
    for name in names {
        let (a, b) = (dir.join(name), reference.join(name));
        let (a, b) = (std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
        if a != b {
            cluster.fail(&format!(
                "{name}: the farm's file ({} bytes) differs from one process's ({} bytes)",
                a.len(),
                b.len()
            ));
        }
    }
}

#[test]
fn a_slurm_job_array_renders_one_runs_frames_and_resumes_after_sigterm() {
    if !common::vulkan_available() {
        return;
    }
    let Some(tools) = slurm_tools() else {
        return;
    };
    let started = Instant::now();
    let dir = common::scratch_dir("slurm");
    let mut cluster = Cluster::start(&dir, tools);
    eprintln!("cluster up in {:.1} s", started.elapsed().as_secs_f64());

    // A short, small sequence: 6 frames in 3 tasks of 2.
    let small = dir.join("orbit-small.toml");
    orbit_scene(&small, 64, 48, 1);
    let reference = dir.join("reference");
    render_in_one_process(&small, &reference, "0..6");
    let farm = dir.join("farm");
    let job = cluster.submit(&small, &farm, "0..6", 3);
    cluster.wait_done(&job);
    cluster.assert_all_completed(&job, 3);
    for task in 0..3 {
        let log = cluster.task_log(&job, task);
        let expected = format!(
            "rendered 2 frames ({task}..={} at 24 fps, shard {task}/3)",
            task + 3
        );
        if !log.contains(&expected) {
            cluster.fail(&format!("task {task}: no {expected:?} in its log:\n{log}"));
        }
    }
    assert_same_files(&cluster, &farm, &reference, &frame_names(0..6));
    eprintln!(
        "array of 3 done in {:.1} s",
        started.elapsed().as_secs_f64()
    );

    // Frames slow enough to stop one mid-render (3 tiles, bands of 512x128
    // on a CPU device, at 16 samples each): 6 frames in 2 tasks of 3, task 0
    // rendering 0, 2, 4.
    let slow = dir.join("orbit-slow.toml");
    orbit_scene(&slow, 512, 384, 16);
    let reference = dir.join("reference-slow");
    render_in_one_process(&slow, &reference, "0..6");
    let resumed = dir.join("resumed");
    let job = cluster.submit(&slow, &resumed, "0..6", 2);
    let first = [
        resumed.join("frame_0000.exr"),
        resumed.join("frame_0000.png"),
    ];
    let job_id = job.clone();
    cluster.wait_for("task 0's first frame", JOB_TIMEOUT, |_| {
        first.iter().all(|p| p.exists())
    });
    // Task 0 is now rendering frame 2 (or, if the signal is slow to land,
    // frame 4): which one it stops in is read from its log, not assumed.
    // The script runs vkmarch in the batch step itself (no srun), and
    // `scancel --signal` reaches the batch step only with --batch.
    cluster.client(
        "scancel",
        &["--batch", "--signal=TERM", &format!("{job_id}_0")],
    );
    cluster.wait_done(&job);
    let states = cluster.tasks(&job);
    let expected: BTreeMap<u32, (String, String)> = [
        (0, ("FAILED".to_owned(), "143:0".to_owned())),
        (1, ("COMPLETED".to_owned(), "0:0".to_owned())),
    ]
    .into();
    if states != expected {
        cluster.fail(&format!(
            "after SIGTERM to task 0: {states:?}, expected {expected:?}"
        ));
    }
    let log = cluster.task_log(&job, 0);
    // "interrupted by SIGTERM: K of 3 frame(s) finished and written, the
    // frame in flight discarded: rendering SCENE: frame F (t = ...):
    // interrupted after D of T tiles"
    let stop = log
        .split_once("interrupted by SIGTERM: ")
        .and_then(|(_, rest)| {
            rest.split_once(
                " of 3 frame(s) finished and written, the frame in flight discarded: rendering ",
            )
        })
        .and_then(|(finished, rest)| {
            let (_, rest) = rest.split_once(": frame ")?;
            let (frame, rest) = rest.split_once(' ')?;
            let (_, rest) = rest.split_once("interrupted after ")?;
            let (tiles, _) = rest.split_once(" tiles")?;
            let (done, total) = tiles.split_once(" of ")?;
            Some((
                finished.parse::<usize>().ok()?,
                frame.parse::<u32>().ok()?,
                done.parse::<u32>().ok()?,
                total.parse::<u32>().ok()?,
            ))
        });
    let task_frames = [0u32, 2, 4];
    let finished = match stop {
        Some((finished, frame, done, tiles))
            if (1..3).contains(&finished) && frame == task_frames[finished] && done < tiles =>
        {
            eprintln!("task 0 stopped in frame {frame} after {done} of its {tiles} tiles");
            finished
        }
        _ => cluster.fail(&format!(
            "task 0 did not stop mid-frame after its first:\n{log}"
        )),
    };
    cluster.assert_quiet_validation(&job, 0);
    cluster.assert_quiet_validation(&job, 1);
    // Whole frames only: task 1's three and task 0's finished ones, no
    // temporary.
    let kept = task_frames[..finished].iter().copied().chain([1, 3, 5]);
    assert_same_files(&cluster, &resumed, &reference, &frame_names(kept));

    // The same submission again: task 0 skips what it finished and renders
    // the rest, task 1 has nothing left.
    let job = cluster.submit(&slow, &resumed, "0..6", 2);
    cluster.wait_done(&job);
    cluster.assert_all_completed(&job, 2);
    let resumed_task0 = format!("shard 0/2, skipped {finished} existing)");
    for (task, expected) in [(0, resumed_task0.as_str()), (1, "skipped 3")] {
        let log = cluster.task_log(&job, task);
        if !log.contains(expected) {
            cluster.fail(&format!(
                "resubmitted task {task}: no {expected:?} in:\n{log}"
            ));
        }
    }
    assert_same_files(&cluster, &resumed, &reference, &frame_names(0..6));
    eprintln!(
        "stopped, resumed and checked in {:.1} s",
        started.elapsed().as_secs_f64()
    );
}
