//! `vkmarch batch JOBS.toml`: many renders in one process, sharing one
//! Vulkan device and its compiled pipelines, which a farm node would
//! otherwise pay for in every process. Each `[[job]]` table holds `render`'s
//! flags by their long names (with `-` or `_`) plus an optional `name`,
//! over an optional `[defaults]` table; a job deserialises (serde) into the
//! `RenderJob` that clap parses `render`'s flags into, so a job accepts
//! exactly what `render` does. Its errors are placed by the spans of its
//! keys: serde's by the span they carry, planning's by the key of the
//! field they name. A failing job is reported and the rest still run. Every
//! session the batch makes has its validation counts in the report.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

use anyhow::{bail, Context as _};
use serde::{Deserialize, Serialize};
use toml::de::{DeString, DeTable, DeValue, ValueDeserializer};
use toml::Spanned;

use vkmarch::job::Session;
use vkmarch::job_field::{Field, PlanError};
use vkmarch::plan::RenderJob;
use vkmarch::render::RenderOptions;

use super::progress::Progress;
use super::{execute, plan_render, BatchArgs, Cli, RenderPlan};

/// The manifest's shape; the jobs' keys are read with their spans apart.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Manifest {
    #[serde(default)]
    defaults: toml::Table,
    #[serde(default)]
    job: Vec<toml::Table>,
}

/// One job of the manifest, its keys over the defaults deserialised into
/// `render`'s own arguments.
#[derive(Debug)]
struct Job {
    name: String,
    /// 1-based number of its `[[job]]` table (the jobs a sweep expands
    /// into share it).
    number: usize,
    /// Line of the job's `[[job]]` table.
    line: usize,
    spec: RenderJob,
    /// The line of each of its keys (with `_`: `png_aov`), its own or the
    /// defaults', where the errors of planning are placed by their field.
    keys: BTreeMap<String, usize>,
}

impl Job {
    /// The line of `field`'s key, or of the job's table where it has none
    /// (a field left at its default).
    fn line_of(&self, field: Field) -> usize {
        self.keys.get(field.key()).copied().unwrap_or(self.line)
    }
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
    /// Every session the batch made, in order, with its validation counts.
    sessions: Vec<SessionReport>,
}

/// 1-based line of byte `offset` in `text`.
fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].matches('\n').count() + 1
}

/// A job's keys (with `_` for `-`) over the defaults', each with the span
/// of its name and its value.
type Keys<'i> = BTreeMap<String, (Spanned<DeString<'i>>, Spanned<DeValue<'i>>)>;

/// One job: its keys over the defaults' (with `-` or `_`), deserialised
/// straight into `RenderJob`; an error names the manifest, the line of
/// the key at fault (found by its span) and the job.
fn job_from<'i>(
    path: &Path,
    text: &'i str,
    index: usize,
    defaults: &DeTable<'i>,
    table: &Spanned<DeValue<'i>>,
    sweep: Option<&toml::Value>,
) -> anyhow::Result<Vec<Job>> {
    let line = line_of(text, table.span().start);
    let DeValue::Table(keys) = table.get_ref() else {
        bail!(
            "{}:{line}: job {} is not a table",
            path.display(),
            index + 1
        );
    };
    let mut merged = merged_keys(defaults, keys);
    let key_line = |key: &Spanned<DeString<'_>>| line_of(text, key.span().start);
    let at = |key: &str, key_line: usize| {
        format!(
            "{}:{key_line}: job {} key `{key}`",
            path.display(),
            index + 1
        )
    };
    let name = match merged.remove("name") {
        Some((key, value)) => match value.get_ref() {
            DeValue::String(name) => name.to_string(),
            _ => bail!("{}: expected a string", at("name", key_line(&key))),
        },
        None => format!("job {}", index + 1),
    };
    let sweep_line = merged.remove("sweep").map(|(key, _)| key_line(&key));
    if !merged.contains_key("scene") {
        bail!(
            "{}:{line}: job {} ({name}) has no `scene`",
            path.display(),
            index + 1
        );
    }
    let spec = deserialized_job(&merged, table.span()).map_err(|err| {
        // The key whose name or value the error's span falls in.
        let span = err.span().unwrap_or(table.span());
        let message = job_key_message(err.message());
        match key_at(&merged, span) {
            Some((name, key)) => {
                anyhow::anyhow!("{}: {message}", at(name, key_line(key)))
            }
            None => anyhow::anyhow!(
                "{}:{line}: job {} ({name}): {message}",
                path.display(),
                index + 1,
            ),
        }
    })?;
    let keys = merged
        .iter()
        .map(|(name, (key, _))| (name.clone(), key_line(key)))
        .collect();
    let job = Job {
        name,
        number: index + 1,
        line,
        spec,
        keys,
    };
    match (sweep, sweep_line) {
        (Some(sweep), Some(sweep_line)) => Sweep::parse(sweep)
            .and_then(|sweep| sweep.expand(&job))
            .map_err(|message| anyhow::anyhow!("{}: {message}", at("sweep", sweep_line))),
        _ => Ok(vec![job]),
    }
}

/// serde's message about a job's keys, with `name` and `sweep` (read
/// apart from `render`'s flags) among the keys it expects, and the
/// nearest of them suggested for a misspelt one.
fn job_key_message(message: &str) -> String {
    let message = message.replacen("expected one of ", "expected one of `name`, `sweep`, ", 1);
    vkmarch::suggest::with_suggestion(&message)
}

/// A job's `sweep = { "KEY" = [V, ...] }` (or `{ from = A, to = B, count
/// = N }` for N evenly spaced numbers from A to B): one job per value, each
/// with `--set KEY=V` after the job's own `set`.
#[derive(Debug, Clone, PartialEq)]
struct Sweep {
    key: String,
    values: Vec<toml::Value>,
}

impl Sweep {
    fn parse(value: &toml::Value) -> Result<Self, String> {
        let toml::Value::Table(table) = value else {
            return Err(format!(
                "expected a table of one scene key and its values, as sweep = {{ \"object.radius\" = [0.5, 1.0] }}, got {value}"
            ));
        };
        let mut entries = table.iter();
        let (Some((key, values)), None) = (entries.next(), entries.next()) else {
            return Err(format!(
                "sweeps one scene key, got {}; for a grid of values, write a job per value of the other keys",
                table.len()
            ));
        };
        let values = match values {
            toml::Value::Array(values) => values.clone(),
            toml::Value::Table(range) => Self::range(range)?,
            other => {
                return Err(format!(
                    "{key}: expected an array of values or {{ from = A, to = B, count = N }}, got {other}"
                ))
            }
        };
        if values.is_empty() {
            return Err(format!("{key}: no values to sweep"));
        }
        Ok(Self {
            key: key.clone(),
            values,
        })
    }

    /// `{ from = A, to = B, count = N }`: N numbers from A to B, both
    /// included, evenly spaced.
    fn range(range: &toml::Table) -> Result<Vec<toml::Value>, String> {
        let number = |name: &str| match range.get(name) {
            Some(toml::Value::Float(v)) if v.is_finite() => Ok(*v),
            Some(toml::Value::Integer(v)) => Ok(*v as f64),
            Some(other) => Err(format!("`{name}` must be a finite number, got {other}")),
            None => Err(format!(
                "a range needs `from`, `to` and `count`; `{name}` is missing"
            )),
        };
        if let Some(unknown) = range
            .keys()
            .find(|k| !["from", "to", "count"].contains(&k.as_str()))
        {
            return Err(vkmarch::suggest::with_suggestion(&format!(
                "unknown field `{unknown}` of a range, expected one of `from`, `to`, `count`"
            )));
        }
        let (from, to) = (number("from")?, number("to")?);
        let count = match range.get("count") {
            Some(toml::Value::Integer(n)) if (2..=100_000).contains(n) => *n as usize,
            Some(other) => {
                return Err(format!(
                    "`count` must be a whole number from 2 to 100000, got {other}"
                ))
            }
            None => return Err("a range needs `from`, `to` and `count`; `count` is missing".into()),
        };
        // Scene values are f32: each value as the shortest decimal of its
        // f32, so that 0.3 is not written 0.30000000000000004.
        let value = |i: usize| {
            let exact = from + (to - from) * i as f64 / (count - 1) as f64;
            (exact as f32).to_string().parse().unwrap_or(exact)
        };
        Ok((0..count).map(|i| toml::Value::Float(value(i))).collect())
    }

    /// The jobs of `job` swept: one per value, named by it, its outputs'
    /// `{index}` (zero-padded to the count's width) and `{value}`
    /// replaced, which every output path must use where there is more
    /// than one value.
    fn expand(&self, job: &Job) -> Result<Vec<Job>, String> {
        let spec = &job.spec;
        let paths = || {
            std::iter::once(&spec.output)
                .chain(&spec.png)
                .chain(&spec.stats)
                .chain(&spec.contact_sheet)
                .chain(&spec.movie)
        };
        if self.values.len() > 1 {
            if let Some(same) = paths().find(|path| {
                let text = path.to_string_lossy();
                !text.contains("{index}") && !text.contains("{value}")
            }) {
                return Err(format!(
                    "{} values of {} would all write {}: put {{index}} or {{value}} in its name",
                    self.values.len(),
                    self.key,
                    same.display()
                ));
            }
        }
        let width = (self.values.len() - 1).to_string().len();
        Ok(self
            .values
            .iter()
            .enumerate()
            .map(|(index, value)| {
                let (index, text) = (format!("{index:0width$}"), path_text(value));
                let fill = |path: &std::path::Path| {
                    std::path::PathBuf::from(
                        path.to_string_lossy()
                            .replace("{index}", &index)
                            .replace("{value}", &text),
                    )
                };
                let mut spec = RenderJob {
                    output: fill(&spec.output),
                    png: spec.png.as_deref().map(fill),
                    stats: spec.stats.as_deref().map(fill),
                    contact_sheet: spec.contact_sheet.as_deref().map(fill),
                    movie: spec.movie.as_deref().map(fill),
                    ..spec.clone()
                };
                spec.set.push(format!("{}={value}", self.key));
                Job {
                    name: format!("{} [{}={text}]", job.name, self.key),
                    spec,
                    keys: job.keys.clone(),
                    ..*job
                }
            })
            .collect())
    }
}

/// A swept value as it goes into a file name: a string as it is, an array's
/// items joined by `_`, anything else as TOML writes it.
fn path_text(value: &toml::Value) -> String {
    match value {
        toml::Value::String(text) => text.clone(),
        toml::Value::Array(items) => items.iter().map(path_text).collect::<Vec<_>>().join("_"),
        other => other.to_string(),
    }
}

/// The job's `keys` over the `defaults`, each named with `_` for `-`.
fn merged_keys<'i>(defaults: &DeTable<'i>, keys: &DeTable<'i>) -> Keys<'i> {
    let mut merged = BTreeMap::new();
    for (key, value) in defaults.iter().chain(keys.iter()) {
        let name = key.get_ref().replace('-', "_");
        let renamed = Spanned::new(key.span(), DeString::Owned(name.clone()));
        merged.insert(name, (renamed, value.clone()));
    }
    merged
}

/// The job's keys deserialised into `render`'s arguments, as one table
/// spanning the job's.
fn deserialized_job(
    keys: &Keys<'_>,
    span: std::ops::Range<usize>,
) -> Result<RenderJob, toml::de::Error> {
    let mut table = DeTable::new();
    for (key, value) in keys.values() {
        table.insert(key.clone(), value.clone());
    }
    RenderJob::deserialize(ValueDeserializer::from(Spanned::new(
        span,
        DeValue::Table(table),
    )))
}

/// The key whose name, or whose value, `span` falls in.
fn key_at<'k, 'i>(
    keys: &'k Keys<'i>,
    span: std::ops::Range<usize>,
) -> Option<(&'k str, &'k Spanned<DeString<'i>>)> {
    keys.iter().find_map(|(name, (key, value))| {
        let (key_span, value) = (key.span(), value.span());
        let in_key =
            key_span.start <= span.start && span.start < key_span.end.max(key_span.start + 1);
        let in_value = value.start <= span.start && span.end <= value.end;
        (in_key || in_value).then_some((name.as_str(), key))
    })
}

fn load(path: &Path) -> anyhow::Result<Vec<Job>> {
    let text = vkmarch::input::read_bounded_text(path, vkmarch::scene::MAX_SCENE_BYTES)
        .with_context(|| format!("cannot read the manifest {}", path.display()))?;
    let syntax_error = |err: toml::de::Error| {
        let line = err.span().map_or_else(String::new, |span| {
            format!(":{}", line_of(&text, span.start))
        });
        anyhow::anyhow!("{}{line}: {}", path.display(), err.message())
    };
    // The shape first (only `[defaults]` and `[[job]]`, each a table),
    // then each job's keys with their spans.
    let manifest: Manifest = toml::from_str(&text).map_err(syntax_error)?;
    if manifest.job.is_empty() {
        bail!("{}: no [[job]] tables", path.display());
    }
    let root = DeTable::parse(&text).map_err(syntax_error)?.into_inner();
    let defaults = match root.get("defaults").map(Spanned::get_ref) {
        Some(DeValue::Table(defaults)) => defaults.clone(),
        _ => DeTable::new(),
    };
    let Some(DeValue::Array(jobs)) = root.get("job").map(Spanned::get_ref) else {
        bail!("{}: no [[job]] tables", path.display());
    };
    let mut expanded = Vec::new();
    for (index, table) in jobs.iter().enumerate() {
        let sweep = manifest.job[index]
            .get("sweep")
            .or_else(|| manifest.defaults.get("sweep"));
        expanded.extend(job_from(path, &text, index, &defaults, table, sweep)?);
    }
    Ok(expanded)
}

/// `err` prefixed with the manifest's file and the line of the key of the
/// field it names, else of the job's table.
fn place(path: &Path, job: &Job, err: &PlanError) -> String {
    format!(
        "{}:{}: job {} ({}): {err}",
        path.display(),
        job.line_of(err.field()),
        job.number,
        job.name
    )
}

/// What the validation layer said of one session of the batch, read once
/// its instance is gone so that the leak checks have run.
#[derive(Serialize, Debug, Clone, PartialEq, Eq)]
struct SessionReport {
    /// The jobs that ran in the session, by name.
    jobs: Vec<String>,
    validation_errors: usize,
    validation_warnings: usize,
    /// Whether the instance was destroyed, so the layer checked for leaks:
    /// not after an abandoned device, whose objects are leaked on purpose.
    leak_checked: bool,
}

/// The session the batch renders in, made again when a job needs other
/// renderer options or the device is lost, and the reports of those it
/// has closed: every session's validation counts reach the batch report.
struct Sessions<'a> {
    cli: &'a Cli,
    open: Option<OpenSession>,
    closed: Vec<SessionReport>,
}

struct OpenSession {
    options: RenderOptions,
    session: Session,
    jobs: Vec<String>,
}

impl<'a> Sessions<'a> {
    fn new(cli: &'a Cli) -> Self {
        Self {
            cli,
            open: None,
            closed: Vec::new(),
        }
    }

    /// A session with `options` for the job `name`: the open one if its
    /// options match, else a new one (the old one is closed first).
    fn for_job(&mut self, options: &RenderOptions, name: &str) -> anyhow::Result<&mut Session> {
        if self
            .open
            .as_ref()
            .is_some_and(|open| open.options != *options)
        {
            self.close();
        }
        if self.open.is_none() {
            self.open = Some(OpenSession {
                options: options.clone(),
                session: self.cli.new_session(options.clone())?,
                jobs: Vec::new(),
            });
        }
        let open = self.open.as_mut().expect("a session was opened above");
        open.jobs.push(name.to_owned());
        Ok(&mut open.session)
    }

    /// Destroys the open session, if any, and keeps its validation report.
    fn close(&mut self) {
        let Some(open) = self.open.take() else {
            return;
        };
        let log = open.session.instance.validation_log();
        let instance = std::sync::Arc::downgrade(&open.session.instance);
        drop(open.session);
        self.closed.push(SessionReport {
            jobs: open.jobs,
            validation_errors: log.errors(),
            validation_warnings: log.warnings(),
            leak_checked: instance.upgrade().is_none(),
        });
    }

    /// Closes the open session and returns every session's report.
    fn finish(mut self) -> Vec<SessionReport> {
        self.close();
        self.closed
    }
}

/// Why the validation layer fails the batch, if it does: errors in any
/// session, not only the last.
fn validation_failure(sessions: &[SessionReport]) -> Option<String> {
    let errors: usize = sessions.iter().map(|s| s.validation_errors).sum();
    if errors == 0 {
        return None;
    }
    let with_errors = sessions.iter().filter(|s| s.validation_errors > 0).count();
    Some(format!(
        "the Vulkan validation layer reported {errors} error(s), in {with_errors} of {} session(s)",
        sessions.len()
    ))
}

impl JobReport {
    fn new(name: &str) -> Self {
        Self {
            name: name.to_owned(),
            status: Status::Ok,
            error: None,
            wall_s: 0.0,
            gpu_ms: 0.0,
            frames_rendered: 0,
            frames_skipped: 0,
            pipelines_compiled: 0,
            outputs: Vec::new(),
        }
    }

    fn fail(&mut self, message: String) {
        eprintln!("vkmarch: error: {message}");
        self.status = Status::Failed;
        self.error = Some(message);
    }
}

/// Whether `error` left the device unable to take more work.
fn loses_device(error: &anyhow::Error) -> bool {
    error.chain().any(|e| {
        e.downcast_ref::<vkmarch::Error>()
            .is_some_and(vkmarch::Error::loses_device)
    })
}

/// Runs every job of the manifest: load it, run each job in turn in the
/// batch's sessions, report, then decide the exit.
pub fn run(cli: &Cli, args: &BatchArgs) -> anyhow::Result<()> {
    let started = Instant::now();
    let jobs = load(&args.manifest)?;
    let report_file = args.report.as_deref().filter(|p| *p != Path::new("-"));
    if let Some(path) = report_file {
        vkmarch::output::check_output_path(path).context("--report")?;
    }
    let jobs = generic_for_sweeps(jobs);
    let mut sessions = Sessions::new(cli);
    let reports: Vec<JobReport> = jobs
        .iter()
        .map(|job| run_job(cli, &args.manifest, &mut sessions, job))
        .collect::<anyhow::Result<_>>()?;
    let sessions = sessions.finish();
    let report = Report::new(&args.manifest, reports, sessions, started);
    write_report(args, &report)?;
    if !cli.quiet {
        eprintln!(
            "vkmarch: batch {}: {}",
            args.manifest.display(),
            report.summary()
        );
    }
    report.verdict()
}

/// `jobs` with the generic kernel for every job whose scene file another
/// job renders too, unless it says `specialize`: those jobs are a sweep of
/// the scene's values, which the generic kernel reads from the parameter
/// block, so the sweep compiles one kernel where a specialised one per
/// value would each pay naga, the driver and its first-dispatch compile
/// (BENCHMARKS.md, "Sweeps").
fn generic_for_sweeps(mut jobs: Vec<Job>) -> Vec<Job> {
    let file = |job: &Job| {
        std::fs::canonicalize(&job.spec.scene).unwrap_or_else(|_| job.spec.scene.clone())
    };
    let mut renders: BTreeMap<std::path::PathBuf, usize> = BTreeMap::new();
    for job in &jobs {
        *renders.entry(file(job)).or_default() += 1;
    }
    for job in &mut jobs {
        if job.spec.specialize.is_none() && renders[&file(job)] > 1 {
            job.spec.specialize = Some("never".into());
        }
    }
    jobs
}

/// Plans and renders one job, in the batch's session; a failure is
/// printed and kept in the job's report, and the batch goes on.
fn run_job(
    cli: &Cli,
    manifest: &Path,
    sessions: &mut Sessions<'_>,
    job: &Job,
) -> anyhow::Result<JobReport> {
    let started = Instant::now();
    let mut report = JobReport::new(&job.name);
    if vkmarch::interrupt::requested() {
        report.status = Status::Skipped;
        report.error = Some("not started: the batch was interrupted".into());
        return Ok(report);
    }
    match plan_render(&job.spec, |name| std::env::var(name).ok()) {
        Ok(plan) => {
            let title = format!("job {} ({})", job.number, job.name);
            render_job(cli, sessions, &title, &plan, started, &mut report)?;
        }
        Err(err) => {
            report.fail(place(manifest, job, &err));
            report.wall_s = started.elapsed().as_secs_f64();
        }
    }
    Ok(report)
}

/// Renders a job's `plan` in the batch's session, into its `report`; a
/// failure is kept there, and a lost device closes the session.
fn render_job(
    cli: &Cli,
    sessions: &mut Sessions<'_>,
    title: &str,
    plan: &RenderPlan,
    started: Instant,
    report: &mut JobReport,
) -> anyhow::Result<()> {
    plan.remove_stale_temporaries();
    let progress = Progress::new(cli.quiet, plan.frame_count(), plan.range.is_some())?;
    report.frames_skipped = plan.skipped;
    if plan.movie.is_some() {
        if let Err(err) = super::movie::check_ffmpeg() {
            report.fail(format!("{title}: --movie: {err:#}"));
            return Ok(());
        }
    }
    if plan.is_empty() {
        progress.note(&format!("{title}: {}", plan.nothing_to_do()));
        report.status = Status::Skipped;
        if let Some(movie) = &plan.movie {
            if let Err(err) = super::movie::make(movie, cli.quiet) {
                report.fail(format!("{title}: {err:#}"));
            }
        }
        return Ok(());
    }
    progress.note(&format!("{title}: rendering {}", plan.scene.display()));
    for note in &plan.notes {
        progress.note(&format!("{title}: {note}"));
    }
    let session = match sessions.for_job(&plan.options, &report.name) {
        Ok(session) => session,
        Err(err) => {
            report.fail(format!("{title}: {err:#}"));
            return Ok(());
        }
    };
    let pipelines_before = session.renderer.compiled_pipelines();
    let executed = execute(session, plan, progress);
    report.pipelines_compiled = session.renderer.compiled_pipelines() - pipelines_before;
    let outcome = match executed {
        Ok(outcome) => outcome,
        Err(failed) => {
            report.fail(format!("{title}: {:#}", failed.error));
            if loses_device(&failed.error) {
                // The next job gets a new device rather than fail on this one.
                sessions.close();
            }
            failed.outcome
        }
    };
    report.outputs = outcome
        .outputs
        .iter()
        .map(|p| p.display().to_string())
        .collect();
    if let (Some(movie), Status::Ok) = (&plan.movie, report.status) {
        match super::movie::make(movie, cli.quiet) {
            Ok(()) => report.outputs.push(movie.path.display().to_string()),
            Err(err) => report.fail(format!("{title}: {err:#}")),
        }
    }
    report.wall_s = started.elapsed().as_secs_f64();
    report.gpu_ms = outcome.gpu_ms;
    report.frames_rendered = outcome.rendered;
    Ok(())
}

impl Report {
    fn new(
        manifest: &Path,
        jobs: Vec<JobReport>,
        sessions: Vec<SessionReport>,
        started: Instant,
    ) -> Self {
        let count = |status| jobs.iter().filter(|r| r.status == status).count();
        Self {
            manifest: manifest.display().to_string(),
            ok: count(Status::Ok),
            failed: count(Status::Failed),
            skipped: count(Status::Skipped),
            wall_s: started.elapsed().as_secs_f64(),
            gpu_ms: jobs.iter().map(|r| r.gpu_ms).sum(),
            jobs,
            sessions,
        }
    }

    /// The line printed after the batch.
    fn summary(&self) -> String {
        format!(
            "{} job(s) ok, {} failed, {} skipped in {} (GPU {} in all)",
            self.ok,
            self.failed,
            self.skipped,
            super::millis(self.wall_s * 1e3),
            super::millis(self.gpu_ms)
        )
    }

    /// The batch's exit: an error if it was interrupted, a job failed or
    /// the validation layer reported errors in any session.
    fn verdict(&self) -> anyhow::Result<()> {
        let validation = validation_failure(&self.sessions);
        if vkmarch::interrupt::requested() {
            let signal = super::signals::received().unwrap_or("a stop request");
            bail!(
                "interrupted by {signal}: {} of {} job(s) finished",
                self.ok,
                self.jobs.len()
            );
        }
        if self.failed > 0 {
            let validation = validation.map_or_else(String::new, |v| format!("; {v}"));
            bail!(
                "{} of {} job(s) in {} failed{validation}",
                self.failed,
                self.jobs.len(),
                self.manifest
            );
        }
        match validation {
            Some(message) => Err(anyhow::anyhow!(message)),
            None => Ok(()),
        }
    }
}

/// Writes the report where `--report` says: a file, or stdout for `-`.
fn write_report(args: &BatchArgs, report: &Report) -> anyhow::Result<()> {
    let json = serde_json::to_vec_pretty(report).context("the batch report")?;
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
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn jobs(text: &str) -> anyhow::Result<Vec<Job>> {
        // One file per call: tests run in parallel, and two manifests of
        // one length once shared a name and read each other half-written.
        static CALLS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
        let call = CALLS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let dir = std::env::temp_dir().join(format!("vkmarch-batch-unit-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(format!("m{call}.toml"));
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
        let args = &parsed[0].spec;
        assert_eq!(args.scene, Path::new("s.toml"));
        assert_eq!(args.output, Path::new("a.exr"));
        assert_eq!(args.exposure, Some(-1.5));
        assert_eq!(args.width, Some(64));
        assert_eq!(args.png_aov, ["steps", "normal"]);
        assert!(args.skip_existing && !args.split_aovs);
        // The flags' defaults, as `render` has them.
        assert_eq!((args.tile.as_str(), args.timeout), ("auto", 60.0));
        let keys: Vec<_> = parsed[0]
            .keys
            .iter()
            .map(|(key, line)| (key.as_str(), *line))
            .collect();
        assert_eq!(
            keys,
            [
                ("exposure", 12),
                ("output", 9),
                ("png_aov", 10),
                ("scene", 8),
                ("skip_existing", 3),
                ("split_aovs", 4),
                ("width", 11)
            ]
        );
    }

    #[test]
    fn text_flags_take_numbers_and_arrays_as_the_command_line_writes_them() {
        let parsed = jobs(
            "[[job]]\nscene = \"s\"\noutput = \"o.exr\"\nframes = 3\ntile = 64\nregion = [0, 0, 8, 4]\naov = [\"beauty\", \"steps\"]\nhalf = \"beauty,normal\"\nset = \"render.spp=2\"\nmiss-depth = inf\n",
        )
        .unwrap();
        let args = &parsed[0].spec;
        assert_eq!(args.frames.as_deref(), Some("3"));
        assert_eq!(args.tile, "64");
        assert_eq!(args.region.as_deref(), Some("0,0,8,4"));
        assert_eq!(args.aov.as_deref(), Some("beauty,steps"));
        assert_eq!(args.half, ["beauty", "normal"]);
        assert_eq!(args.set, ["render.spp=2"]);
        assert_eq!(args.miss_depth, Some(f32::INFINITY));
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
        // Serde's own errors, placed by the span of the key at fault.
        let err = jobs("[[job]]\nscene = \"s\"\noutput = \"o.exr\"\nwidht = 3\n")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains(":4: job 1 key `widht`: unknown field `widht`"),
            "{err}"
        );
        let err = jobs("[defaults]\nwidth = -3\n[[job]]\nscene = \"s\"\noutput = \"o.exr\"\n")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains(":2: job 1 key `width`: invalid value"),
            "{err}"
        );
        let err = jobs("[[job]]\nname = \"n\"\nscene = \"s\"\n")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains(":1: job 1 (n): missing field `output`"),
            "{err}"
        );
    }

    #[test]
    fn the_deploy_manifest_parses_as_render_flags() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("deploy/jobs.toml");
        let jobs = load(&path).unwrap();
        assert_eq!(jobs.len(), 2);
        for job in &jobs {
            let args = &job.spec;
            assert!(
                args.skip_existing && args.width == Some(320),
                "{}",
                job.name
            );
        }
    }

    /// The error of planning the only job of `manifest`, placed.
    fn planning_error(manifest: &str) -> String {
        let parsed = jobs(manifest).unwrap();
        let err = plan_render(&parsed[0].spec, |_| None).unwrap_err();
        place(Path::new("m.toml"), &parsed[0], &err)
    }

    #[test]
    fn planning_errors_point_at_the_line_of_their_fields_key() {
        let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/seed/flat.toml");
        let out = std::env::temp_dir().join("vkmarch-batch-unit-place.exr");
        let job = |keys: &str| {
            format!(
                "[[job]]\nscene = \"{}\"\noutput = \"{}\"\n{keys}",
                scene.display(),
                out.display()
            )
        };
        // A bad value in [defaults] is placed on the defaults' line ...
        assert_eq!(
            planning_error(&format!(
                "[defaults]\nwidth = 8\nframes = \"5..2\"\n\n{}",
                job("")
            )),
            "m.toml:3: job 1 (job 1): --frames: 5..2 has no frames: the end must be past the start (A..B excludes B)"
        );
        // ... and in the job's table on its key's line, whatever the
        // message says: `--png` names --aov too.
        assert_eq!(
            planning_error(&job("width = 8\nframes = \"5..2\"\n")),
            "m.toml:5: job 1 (job 1): --frames: 5..2 has no frames: the end must be past the start (A..B excludes B)"
        );
        let err = planning_error(&job("aov = \"steps\"\npng = \"a.png\"\n"));
        assert!(
            err.starts_with("m.toml:5: job 1 (job 1): --png writes the beauty, which --aov"),
            "{err}"
        );
        // The scene's errors are the scene key's, which leads the table here.
        let err =
            planning_error("[[job]]\nname = \"n\"\nscene = \"no-such.toml\"\noutput = \"o.exr\"\n");
        assert!(
            err.starts_with("m.toml:3: job 1 (n): no-such.toml: cannot read the scene file"),
            "{err}"
        );
        // A field the job does not set is placed on the job's table.
        let parsed = jobs(&format!("\n\n{}", job(""))).unwrap();
        assert_eq!(
            place(
                Path::new("m.toml"),
                &parsed[0],
                &PlanError::invalid(Field::Tile, "x")
            ),
            "m.toml:3: job 1 (job 1): --tile: x"
        );
    }

    #[test]
    fn validation_errors_of_any_session_fail_the_batch() {
        let session = |jobs: &[&str], errors: usize| SessionReport {
            jobs: jobs.iter().map(|j| (*j).to_owned()).collect(),
            validation_errors: errors,
            validation_warnings: 0,
            leak_checked: true,
        };
        // The session replaced after its first job had the errors, the last none.
        let sessions = [session(&["a"], 2), session(&["b", "c"], 0)];
        assert_eq!(
            validation_failure(&sessions).as_deref(),
            Some("the Vulkan validation layer reported 2 error(s), in 1 of 2 session(s)")
        );
        assert_eq!(validation_failure(&sessions[1..]), None);
        assert_eq!(validation_failure(&[]), None);
    }
}
