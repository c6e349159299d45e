//! `vkmarch batch JOBS.toml`: many renders in one process, sharing one
//! Vulkan device and its compiled pipelines, which a farm node would
//! otherwise pay for in every process. Each `[[job]]` table holds `render`'s
//! flags by their long names (with `-` or `_`) plus an optional `name`,
//! over an optional `[defaults]` table; a job becomes an argument list that
//! the same clap `RenderArgs` parses, so a job accepts exactly what `render`
//! does. A failing job is reported and the rest still run.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

use anyhow::{bail, Context as _};
use clap::Parser;
use serde::{Deserialize, Serialize};
use toml::Spanned;

use vkmarch::job::Session;
use vkmarch::render::RenderOptions;
use vkmarch::vk::Instance;

use super::progress::Progress;
use super::{execute, plan_render, BatchArgs, Cli, RenderArgs};

type Keys = BTreeMap<Spanned<String>, Spanned<toml::Value>>;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Manifest {
    #[serde(default)]
    defaults: Keys,
    #[serde(default)]
    job: Vec<Spanned<Keys>>,
}

/// A job's flags as `render` parses them.
#[derive(Parser)]
#[command(name = "render", no_binary_name = true)]
struct JobArgs {
    #[command(flatten)]
    render: RenderArgs,
}

/// One job of the manifest, ready to parse.
#[derive(Debug)]
struct Job {
    name: String,
    /// Line of the job's `[[job]]` table.
    line: usize,
    argv: Vec<String>,
    /// Each key's long flag (`--png-aov`) and the line it is on.
    flags: Vec<(String, usize)>,
}

#[derive(Serialize, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
enum Status {
    Ok,
    Failed,
    Skipped,
}

#[derive(Serialize)]
struct JobReport {
    name: String,
    status: Status,
    error: Option<String>,
    wall_s: f64,
    gpu_ms: f64,
    frames_rendered: usize,
    frames_skipped: usize,
    /// Pipelines this job compiled; 0 when it reused those of earlier jobs.
    pipelines_compiled: usize,
    outputs: Vec<String>,
}

#[derive(Serialize)]
struct Report {
    manifest: String,
    jobs: Vec<JobReport>,
    ok: usize,
    failed: usize,
    skipped: usize,
    wall_s: f64,
    gpu_ms: f64,
}

/// 1-based line of byte `offset` in `text`.
fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].matches('\n').count() + 1
}

/// The argument list of one job's keys: `scene` is the positional scene
/// file, `true` a bare flag, `false` leaves it out, arrays join with commas.
fn job_from(
    path: &Path,
    text: &str,
    index: usize,
    defaults: &Keys,
    table: &Spanned<Keys>,
) -> anyhow::Result<Job> {
    let line = line_of(text, table.span().start);
    let mut merged: BTreeMap<String, (&Spanned<toml::Value>, usize)> = BTreeMap::new();
    for (key, value) in defaults.iter().chain(table.get_ref()) {
        let name = key.get_ref().replace('_', "-");
        merged.insert(name, (value, line_of(text, key.span().start)));
    }
    let mut job_name = format!("job {}", index + 1);
    let mut positional = None;
    let mut argv = Vec::new();
    let mut flags = Vec::new();
    for (key, (value, key_line)) in &merged {
        let at = || {
            format!(
                "{}:{key_line}: job {} key `{key}`",
                path.display(),
                index + 1
            )
        };
        // Each override is a flag of its own: a value may hold commas.
        if let ("set", toml::Value::Array(items)) = (key.as_str(), value.get_ref()) {
            for item in items {
                let toml::Value::String(text) = item else {
                    bail!("{}: each override is a \"KEY=VALUE\" string", at());
                };
                flags.push(("--set".into(), *key_line));
                argv.push(format!("--set={text}"));
            }
            continue;
        }
        let text = match value.get_ref() {
            toml::Value::String(s) => s.clone(),
            toml::Value::Integer(n) => n.to_string(),
            toml::Value::Float(x) => x.to_string(),
            toml::Value::Boolean(_) if key == "name" || key == "scene" => {
                bail!("{}: expected a string", at())
            }
            toml::Value::Boolean(true) => {
                flags.push((format!("--{key}"), *key_line));
                argv.push(format!("--{key}"));
                continue;
            }
            toml::Value::Boolean(false) => continue,
            toml::Value::Array(items) => items
                .iter()
                .map(|item| match item {
                    toml::Value::String(s) => Ok(s.clone()),
                    toml::Value::Integer(n) => Ok(n.to_string()),
                    toml::Value::Float(x) => Ok(x.to_string()),
                    _ => bail!("{}: array items must be strings or numbers", at()),
                })
                .collect::<anyhow::Result<Vec<_>>>()?
                .join(","),
            toml::Value::Table(_) | toml::Value::Datetime(_) => bail!(
                "{}: expected a string, number, boolean or array of `render`'s --{key}",
                at()
            ),
        };
        match key.as_str() {
            "name" => job_name = text,
            "scene" => positional = Some(text),
            _ => {
                flags.push((format!("--{key}"), *key_line));
                argv.push(format!("--{key}={text}"));
            }
        }
    }
    let Some(scene) = positional else {
        bail!(
            "{}:{line}: job {} ({job_name}) has no `scene`",
            path.display(),
            index + 1
        );
    };
    argv.insert(0, scene);
    Ok(Job {
        name: job_name,
        line,
        argv,
        flags,
    })
}

fn load(path: &Path) -> anyhow::Result<Vec<Job>> {
    let text = vkmarch::input::read_bounded_text(path, vkmarch::scene::MAX_SCENE_BYTES)
        .with_context(|| format!("cannot read the manifest {}", path.display()))?;
    let manifest: Manifest = toml::from_str(&text).map_err(|err| {
        let line = err.span().map_or_else(String::new, |span| {
            format!(":{}", line_of(&text, span.start))
        });
        anyhow::anyhow!("{}{line}: {}", path.display(), err.message())
    })?;
    if manifest.job.is_empty() {
        bail!("{}: no [[job]] tables", path.display());
    }
    manifest
        .job
        .iter()
        .enumerate()
        .map(|(index, table)| job_from(path, &text, index, &manifest.defaults, table))
        .collect()
}

/// `err` prefixed with the manifest's file and the line of the key it
/// names (`--width: ...`), else of the job's table.
fn locate(path: &Path, job: &Job, index: usize, err: &str) -> String {
    let line = job
        .flags
        .iter()
        .filter_map(|(flag, line)| {
            let at = err.find(flag.as_str())?;
            let after = err[at + flag.len()..].chars().next();
            // `--png` is not `--png-aov`.
            (!after.is_some_and(|c| c.is_alphanumeric() || c == '-')).then_some((at, *line))
        })
        .min()
        .map_or(job.line, |(_, line)| line);
    format!(
        "{}:{line}: job {} ({}): {err}",
        path.display(),
        index + 1,
        job.name
    )
}

fn same_options(a: &RenderOptions, b: &RenderOptions) -> bool {
    a.tile == b.tile && a.timeout == b.timeout && a.device_memory_limit == b.device_memory_limit
}

pub fn run(cli: &Cli, args: &BatchArgs) -> anyhow::Result<Option<std::sync::Arc<Instance>>> {
    let started = Instant::now();
    let jobs = load(&args.manifest)?;
    let report_file = args.report.as_deref().filter(|p| *p != Path::new("-"));
    if let Some(path) = report_file {
        vkmarch::output::check_output_path(path).context("--report")?;
    }
    let mut session: Option<(RenderOptions, Session)> = None;
    let mut reports = Vec::new();
    for (index, job) in jobs.iter().enumerate() {
        let job_started = Instant::now();
        let mut report = JobReport {
            name: job.name.clone(),
            status: Status::Ok,
            error: None,
            wall_s: 0.0,
            gpu_ms: 0.0,
            frames_rendered: 0,
            frames_skipped: 0,
            pipelines_compiled: 0,
            outputs: Vec::new(),
        };
        let fail = |report: &mut JobReport, message: String| {
            eprintln!("vkmarch: error: {message}");
            report.status = Status::Failed;
            report.error = Some(message);
        };
        if vkmarch::interrupt::requested() {
            report.status = Status::Skipped;
            report.error = Some("not started: the batch was interrupted".into());
            reports.push(report);
            continue;
        }
        let planned = JobArgs::try_parse_from(&job.argv)
            .map_err(|err| {
                let text = err.render().to_string();
                let first = text.lines().next().unwrap_or_default();
                first.trim_start_matches("error: ").to_owned()
            })
            .and_then(|parsed| {
                plan_render(&parsed.render, |name| std::env::var(name).ok())
                    .map_err(|err| format!("{err:#}"))
            });
        let plan = match planned {
            Ok(plan) => plan,
            Err(err) => {
                fail(&mut report, locate(&args.manifest, job, index, &err));
                report.wall_s = job_started.elapsed().as_secs_f64();
                reports.push(report);
                continue;
            }
        };
        let progress = Progress::new(cli.quiet, plan.frame_count(), plan.range.is_some())?;
        report.frames_skipped = plan.skipped;
        if plan.is_empty() {
            progress.note(&format!(
                "job {} ({}): {}",
                index + 1,
                job.name,
                plan.nothing_to_do()
            ));
            report.status = Status::Skipped;
            reports.push(report);
            continue;
        }
        progress.note(&format!(
            "job {} ({}): rendering {}",
            index + 1,
            job.name,
            plan.scene.display()
        ));
        // The renderer's tile size, timeout and memory limit are fixed when it is made.
        if session
            .as_ref()
            .is_some_and(|(options, _)| !same_options(options, &plan.options))
        {
            session = None;
        }
        let current = match session.as_mut() {
            Some((_, current)) => current,
            None => match cli.new_session(plan.options.clone()) {
                Ok(new) => &mut session.insert((plan.options.clone(), new)).1,
                Err(err) => {
                    fail(
                        &mut report,
                        format!("job {} ({}): {err:#}", index + 1, job.name),
                    );
                    reports.push(report);
                    continue;
                }
            },
        };
        let pipelines_before = current.renderer.compiled_pipelines();
        let mut lost_device = false;
        let outcome = match execute(current, &plan, progress) {
            Ok(outcome) => outcome,
            Err(failed) => {
                let message = format!("job {} ({}): {:#}", index + 1, job.name, failed.error);
                fail(&mut report, message);
                if failed.error.chain().any(|e| {
                    e.downcast_ref::<vkmarch::Error>()
                        .is_some_and(vkmarch::Error::loses_device)
                }) {
                    lost_device = true;
                }
                failed.outcome
            }
        };
        report.pipelines_compiled = current.renderer.compiled_pipelines() - pipelines_before;
        if lost_device {
            // The next job gets a new device rather than fail on this one.
            session = None;
        }
        report.wall_s = job_started.elapsed().as_secs_f64();
        report.gpu_ms = outcome.gpu_ms;
        report.frames_rendered = outcome.rendered;
        report.outputs = outcome
            .outputs
            .iter()
            .map(|p| p.display().to_string())
            .collect();
        reports.push(report);
    }
    let count = |status| reports.iter().filter(|r| r.status == status).count();
    let report = Report {
        manifest: args.manifest.display().to_string(),
        ok: count(Status::Ok),
        failed: count(Status::Failed),
        skipped: count(Status::Skipped),
        wall_s: started.elapsed().as_secs_f64(),
        gpu_ms: reports.iter().map(|r| r.gpu_ms).sum(),
        jobs: reports,
    };
    let json = serde_json::to_vec_pretty(&report).context("the batch report")?;
    match &args.report {
        Some(path) if path == Path::new("-") => {
            super::print_out(&format!("{}\n", String::from_utf8_lossy(&json)))?;
        }
        Some(path) => {
            let folders =
                vkmarch::output::OutputFolders::create([path.as_path()]).context("--report")?;
            vkmarch::output::StagedFile::write(path, &json)?.commit()?;
            folders.keep();
        }
        None => {}
    }
    if !cli.quiet {
        eprintln!(
            "vkmarch: batch {}: {} job(s) ok, {} failed, {} skipped in {} (GPU {} in all)",
            args.manifest.display(),
            report.ok,
            report.failed,
            report.skipped,
            super::millis(report.wall_s * 1e3),
            super::millis(report.gpu_ms)
        );
    }
    let instance = session.map(|(_, s)| s.instance);
    if vkmarch::interrupt::requested() {
        let signal = super::signals::received().unwrap_or("a stop request");
        bail!(
            "interrupted by {signal}: {} of {} job(s) finished",
            report.ok,
            report.jobs.len()
        );
    }
    if report.failed > 0 {
        bail!(
            "{} of {} job(s) in {} failed",
            report.failed,
            report.jobs.len(),
            args.manifest.display()
        );
    }
    Ok(instance)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn jobs(text: &str) -> anyhow::Result<Vec<Job>> {
        let dir = std::env::temp_dir().join(format!("vkmarch-batch-unit-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(format!("m{}.toml", text.len()));
        std::fs::write(&path, text).unwrap();
        load(&path)
    }

    #[test]
    fn keys_become_render_flags_over_the_defaults() {
        let parsed = jobs(
            "[defaults]\nwidth = 32\nskip_existing = true\nsplit-aovs = false\n\n[[job]]\nname = \"a\"\nscene = \"s.toml\"\noutput = \"a.exr\"\npng-aov = [\"steps\", \"normal\"]\nwidth = 64\nexposure = -1.5\n",
        )
        .unwrap();
        assert_eq!(parsed.len(), 1);
        assert_eq!(parsed[0].name, "a");
        assert_eq!(parsed[0].line, 6);
        assert_eq!(
            parsed[0].argv,
            [
                "s.toml",
                "--exposure=-1.5",
                "--output=a.exr",
                "--png-aov=steps,normal",
                "--skip-existing",
                "--width=64"
            ]
        );
        let args = JobArgs::try_parse_from(&parsed[0].argv).unwrap().render;
        assert_eq!(args.width, Some(64));
        assert_eq!(args.png_aov, ["steps", "normal"]);
        assert!(args.skip_existing && !args.split_aovs);
    }

    #[test]
    fn manifest_errors_name_file_line_and_key() {
        let err = jobs("[[job]]\noutput = \"a.exr\"\n")
            .unwrap_err()
            .to_string();
        assert!(err.ends_with(":1: job 1 (job 1) has no `scene`"), "{err}");
        let err = jobs("[[job]]\nscene = \"s\"\nframes = { a = 1 }\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains(":3: job 1 key `frames`"), "{err}");
        let err = jobs("[[job]]\nscene = \"s\"\n[[jobs]]\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains(":3: unknown field `jobs`"), "{err}");
        let err = jobs("[defaults]\n").unwrap_err().to_string();
        assert!(err.ends_with(": no [[job]] tables"), "{err}");
    }

    #[test]
    fn the_deploy_manifest_parses_as_render_flags() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("deploy/jobs.toml");
        let jobs = load(&path).unwrap();
        assert_eq!(jobs.len(), 2);
        for job in &jobs {
            let args = JobArgs::try_parse_from(&job.argv)
                .unwrap_or_else(|err| panic!("{}: {err}", job.name))
                .render;
            assert!(
                args.skip_existing && args.width == Some(320),
                "{}",
                job.name
            );
        }
    }

    #[test]
    fn errors_point_at_the_line_of_the_flag_they_name() {
        let parsed = jobs("[[job]]\nscene = \"s\"\npng = \"a.png\"\npng-aov = \"x\"\n").unwrap();
        let job = &parsed[0];
        let path = Path::new("m.toml");
        assert_eq!(
            locate(path, job, 0, "--png-aov: unknown AOV x"),
            "m.toml:4: job 1 (job 1): --png-aov: unknown AOV x"
        );
        assert!(locate(path, job, 0, "--png: no beauty").starts_with("m.toml:3:"));
        assert!(locate(path, job, 0, "s: no such file").starts_with("m.toml:1:"));
    }
}
