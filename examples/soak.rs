//! The soak test (RELIABILITY.md): renders many randomly generated scenes,
//! either all in one process (one session, as `batch` does) or each in its
//! own `vkmarch render` process, and samples memory as it goes, to show that
//! nothing grows and nothing fails over a long unattended run.
//!
//! ```text
//! cargo run --release --example soak -- in-process 1000
//! cargo run --release --example soak -- processes 1000 target/release/vkmarch
//! cargo run --release --example soak -- print 17    # scene 17's text
//! ```
//!
//! Every scene has its own structure, so every render compiles a new kernel:
//! the worst case for caches. Each render writes an EXR with every AOV and a
//! PNG, which are checked and deleted.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use anyhow::{bail, Context};
use vkmarch::film::AovSet;
use vkmarch::job::{RenderRequest, Session};
use vkmarch::render::RenderOptions;
use vkmarch::scene::Scene;
use vkmarch::vk::{DeviceSelector, InstanceOptions};

/// xorshift64*: reproducible scenes without a dependency.
struct Random(u64);

impl Random {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }

    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }

    fn range(&mut self, low: f32, high: f32) -> f32 {
        low + (high - low) * (self.next() >> 40) as f32 / (1u64 << 24) as f32
    }

    fn vec3(&mut self, low: f32, high: f32) -> String {
        format!(
            "[{:.3}, {:.3}, {:.3}]",
            self.range(low, high),
            self.range(low, high),
            self.range(low, high)
        )
    }
}

/// A random object tree as an inline TOML table, `depth` levels at most.
fn node(random: &mut Random, depth: u32) -> String {
    let leaf = depth == 0 || random.below(3) == 0;
    if leaf {
        return match random.below(4) {
            0 => format!(
                "{{ type = \"sphere\", center = {}, radius = {:.3} }}",
                random.vec3(-1.0, 1.0),
                random.range(0.2, 0.8)
            ),
            1 => format!(
                "{{ type = \"box\", center = {}, size = {} }}",
                random.vec3(-1.0, 1.0),
                random.vec3(0.1, 0.6)
            ),
            2 => format!(
                "{{ type = \"round-box\", center = {}, size = {}, radius = 0.05 }}",
                random.vec3(-1.0, 1.0),
                random.vec3(0.1, 0.6)
            ),
            _ => format!(
                "{{ type = \"capsule\", a = {}, b = {}, radius = {:.3} }}",
                random.vec3(-1.0, 1.0),
                random.vec3(-1.0, 1.0),
                random.range(0.05, 0.3)
            ),
        };
    }
    fn children(random: &mut Random, depth: u32) -> String {
        let count = 2 + random.below(3);
        let list: Vec<String> = (0..count).map(|_| node(random, depth - 1)).collect();
        list.join(", ")
    }
    match random.below(6) {
        0 => format!(
            "{{ type = \"union\", children = [{}] }}",
            children(random, depth)
        ),
        1 => {
            let radius = random.range(0.05, 0.4);
            format!(
                "{{ type = \"smooth-union\", radius = {radius:.3}, children = [{}] }}",
                children(random, depth)
            )
        }
        2 => format!(
            "{{ type = \"subtraction\", children = [{}] }}",
            children(random, depth)
        ),
        3 => format!(
            "{{ type = \"rotate\", euler = {}, child = {} }}",
            random.vec3(-90.0, 90.0),
            node(random, depth - 1)
        ),
        4 => format!(
            "{{ type = \"translate\", offset = {}, child = {} }}",
            random.vec3(-0.5, 0.5),
            node(random, depth - 1)
        ),
        _ => format!(
            "{{ type = \"twist\", rate = {:.3}, child = {} }}",
            random.range(-2.0, 2.0),
            node(random, depth - 1)
        ),
    }
}

fn scene_text(seed: u64) -> String {
    let mut random = Random(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1);
    let model = ["normals", "lit", "tutorial-diffuse"][random.below(3) as usize];
    let tracer = ["exact", "enhanced"][random.below(2) as usize];
    let spp = [1, 1, 4][random.below(3) as usize];
    let max_steps = 32 + random.below(97);
    let (x, y) = (random.range(-2.0, 2.0), random.range(-2.0, 2.0));
    format!(
        "version = 1\n\n[render]\nwidth = 64\nheight = 48\nmax_steps = {max_steps}\ntracer = \"{tracer}\"\nspp = {spp}\n\n\
         [camera]\ntype = \"look-at\"\nposition = [{x:.3}, {y:.3}, -5.0]\ntarget = [0.0, 0.0, 0.0]\nfov = 35.0\n\n\
         [shading]\nmodel = \"{model}\"\n\n[[lights]]\nposition = [2.0, 5.0, -3.0]\n\n\
         [object]\ntype = \"union\"\nchildren = [{}]\n",
        node(&mut random, 3),
    )
}

fn resident_mb() -> f64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

fn available_mb() -> f64 {
    let info = std::fs::read_to_string("/proc/meminfo").unwrap_or_default();
    info.lines()
        .find_map(|l| l.strip_prefix("MemAvailable:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

fn check_outputs(exr: &Path, png: &Path) -> anyhow::Result<()> {
    let inspection = vkmarch::output::inspect(exr).with_context(|| format!("{}", exr.display()))?;
    if inspection.report.is_empty() {
        bail!("{}: empty inspection", exr.display());
    }
    image::open(png).with_context(|| format!("{}", png.display()))?;
    std::fs::remove_file(exr)?;
    std::fs::remove_file(png)?;
    Ok(())
}

struct Samples {
    started: Instant,
    rows: Vec<(usize, f64, f64)>,
}

impl Samples {
    fn new() -> Self {
        println!("| renders | seconds | resident MB | available MB |");
        println!("| ---: | ---: | ---: | ---: |");
        Self {
            started: Instant::now(),
            rows: Vec::new(),
        }
    }

    fn sample(&mut self, renders: usize, resident: f64) {
        let available = available_mb();
        println!(
            "| {renders} | {:.1} | {resident:.1} | {available:.0} |",
            self.started.elapsed().as_secs_f64()
        );
        self.rows.push((renders, resident, available));
    }

    fn summary(&self, label: &str) {
        let Some(first) = self.rows.iter().find(|r| r.0 >= 100).or(self.rows.first()) else {
            return;
        };
        let last = self.rows.last().unwrap();
        let peak = self.rows.iter().map(|r| r.1).fold(f64::MIN, f64::max);
        println!(
            "\n{label}: {} renders in {:.1} s; resident {:.1} MB after {} renders, {:.1} MB at the end \
             (growth {:+.1} MB), peak {peak:.1} MB; available memory {:+.0} MB over the run",
            last.0,
            self.started.elapsed().as_secs_f64(),
            first.1,
            first.0,
            last.1,
            last.1 - first.1,
            last.2 - self.rows[0].2,
        );
    }
}

fn in_process(renders: usize, dir: &Path) -> anyhow::Result<()> {
    let mut session = Session::new(
        &InstanceOptions::default(),
        &DeviceSelector::Best,
        RenderOptions::default(),
    )?;
    let mut samples = Samples::new();
    samples.sample(0, resident_mb());
    for index in 0..renders {
        let text = scene_text(index as u64);
        let scene = Scene::parse(&text, &format!("soak-{index}.toml"))
            .with_context(|| format!("generated scene {index}:\n{text}"))?;
        let exr = dir.join(format!("soak-{index}.exr"));
        let png = dir.join(format!("soak-{index}.png"));
        let mut request = RenderRequest::new(scene, AovSet::all(), exr.clone());
        request.png = Some(png.clone());
        session
            .render_to_files(&request)
            .with_context(|| format!("render {index}:\n{text}"))?;
        check_outputs(&exr, &png)?;
        if (index + 1) % 50 == 0 || index + 1 == renders {
            samples.sample(index + 1, resident_mb());
        }
    }
    samples.summary("in one process");
    println!(
        "kernels cached at the end: {}; device memory in use: {:.1} MB",
        session.renderer.cached_pipelines(),
        session.renderer.device().memory_in_use() as f64 / 1e6
    );
    Ok(())
}

fn processes(renders: usize, dir: &Path, binary: &Path) -> anyhow::Result<()> {
    let mut samples = Samples::new();
    samples.sample(0, f64::NAN);
    let mut peak_resident = Vec::with_capacity(renders);
    for index in 0..renders {
        let scene = dir.join(format!("soak-{index}.toml"));
        std::fs::write(&scene, scene_text(index as u64))?;
        let exr = dir.join(format!("soak-{index}.exr"));
        let png = dir.join(format!("soak-{index}.png"));
        let stats = dir.join(format!("soak-{index}.json"));
        let output = Command::new(binary)
            .arg("--quiet")
            .arg("render")
            .arg(&scene)
            .arg("-o")
            .arg(&exr)
            .arg("--png")
            .arg(&png)
            .arg("--aov")
            .arg("all")
            .arg("--stats")
            .arg(&stats)
            .output()
            .with_context(|| format!("cannot run {}", binary.display()))?;
        if !output.status.success() {
            bail!(
                "render {index} failed ({}): {}",
                output.status,
                String::from_utf8_lossy(&output.stderr)
            );
        }
        check_outputs(&exr, &png)?;
        let json: serde_json::Value = serde_json::from_slice(&std::fs::read(&stats)?)?;
        peak_resident.push(json["peak_resident_mb"].as_f64().unwrap_or(f64::NAN));
        std::fs::remove_file(&stats)?;
        std::fs::remove_file(&scene)?;
        if (index + 1) % 50 == 0 || index + 1 == renders {
            let recent = &peak_resident[peak_resident.len().saturating_sub(50)..];
            let mean = recent.iter().sum::<f64>() / recent.len() as f64;
            samples.sample(index + 1, mean);
        }
    }
    samples.summary("one process per render (resident: the mean of the children's peaks)");
    Ok(())
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mode = args.first().map(String::as_str).unwrap_or("in-process");
    let renders: usize = args
        .get(1)
        .map(|n| n.parse())
        .transpose()
        .context("the second argument is the number of renders")?
        .unwrap_or(1000);
    let dir = std::env::temp_dir().join(format!("vkmarch-soak-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let result = match mode {
        "in-process" => in_process(renders, &dir),
        // The scene a failed render had, to reproduce it.
        "print" => {
            print!("{}", scene_text(renders as u64));
            Ok(())
        }
        "processes" => {
            let binary =
                PathBuf::from(args.get(2).map_or("target/release/vkmarch", String::as_str));
            processes(renders, &dir, &binary)
        }
        other => Err(anyhow::anyhow!(
            "unknown mode {other:?}: expected in-process, processes or print"
        )),
    };
    let leftover = std::fs::read_dir(&dir)?.count();
    std::fs::remove_dir_all(&dir)?;
    result?;
    if leftover > 0 {
        bail!("{leftover} file(s) were left in {}", dir.display());
    }
    Ok(())
}
