//! The exhaustive grid: every design of the variables' steps simulated on all cores,
//! each result appended to `OUT.partial` as it completes (so an interrupted run resumes
//! where it stopped), and at the end the rows sorted by grid index into `OUT`. A run
//! can take one shard of the grid (`K/N`: the indices ≡ K mod N, interleaved so that
//! shards cost alike), and `merge` joins the shards' files into exactly the file one
//! run of the whole grid writes.
//!
//! `OUT` is a plain table (the column names, then a row per design) that any CSV reader
//! takes as it is; what identifies the study is in `OUT.json` beside it. The `.partial`
//! file, for `--resume` only, carries the same in `#` lines above its columns.

use super::evaluate::{Evaluation, Evaluator};
use super::problem::Problem;
use rayon::prelude::*;
use std::collections::{BTreeMap, HashSet};
use std::fmt::Write as _;
use std::io::Write as _;
use std::sync::Mutex;
use std::time::{Duration, Instant};

const MAGIC: &str = "# shhs sweep v1";

/// One shard of the grid: indices ≡ `k` (mod `n`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    pub k: u64,
    pub n: u64,
}

impl Shard {
    pub const WHOLE: Shard = Shard { k: 0, n: 1 };

    /// `K/N` with 0 ≤ K < N (Slurm's `$SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT`,
    /// Kubernetes' `$JOB_COMPLETION_INDEX/<completions>`).
    pub fn parse(text: &str) -> Result<Shard, String> {
        let bad = || format!("--shard {text}: write K/N with 0 ≤ K < N, e.g. `--shard 3/16`");
        let (k, n) = text.split_once('/').ok_or_else(bad)?;
        let k: u64 = k.trim().parse().map_err(|_| bad())?;
        let n: u64 = n.trim().parse().map_err(|_| bad())?;
        if n == 0 || k >= n {
            return Err(bad());
        }
        Ok(Shard { k, n })
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.k, self.n)
    }
}

/// What identifies a sweep's file: its study (`Problem::signature`), the size of the
/// whole grid and the shard it holds. A `.partial` carries it in four `#` lines above its
/// columns; a finished file in `OUT.json` beside it.
#[derive(Clone, Debug, PartialEq)]
pub struct Study {
    pub signature: String,
    pub grid: u64,
    pub shard: Shard,
}

impl Study {
    /// The `#` lines of a `.partial` file.
    fn lines(&self) -> String {
        format!(
            "{MAGIC}\n# study: {}\n# grid: {} designs\n# shard: {}\n",
            self.signature, self.grid, self.shard
        )
    }

    /// Read back from those lines.
    fn parse(lines: &[&str], path: &str) -> Result<Study, String> {
        let bad = |what: &str| format!("`{path}` is not a sweep file ({what})");
        let value = |k: usize, key: &str| {
            (lines.get(k).and_then(|l| l.strip_prefix(key)))
                .ok_or_else(|| bad(&format!("no `{}` line", key.trim())))
        };
        if lines.first() != Some(&MAGIC) {
            return Err(bad(&format!("no `{MAGIC}` line")));
        }
        let grid = value(2, "# grid: ")?.trim_end_matches(" designs");
        Ok(Study {
            signature: value(1, "# study: ")?.to_string(),
            grid: grid.parse().map_err(|_| bad("a bad `# grid:` line"))?,
            shard: Shard::parse(value(3, "# shard: ")?)
                .map_err(|_| bad("a bad `# shard:` line"))?,
        })
    }

    /// `OUT.json`'s form.
    fn json(&self) -> serde_json::Value {
        serde_json::json!({
            "format": MAGIC.trim_start_matches("# "),
            "study": self.signature,
            "grid_designs": self.grid,
            "shard": self.shard.to_string(),
        })
    }

    /// Read back from `OUT.json` (at `side`).
    fn from_json(meta: &serde_json::Value, side: &str) -> Result<Study, String> {
        let field = |k: &str| meta.get(k).ok_or_else(|| format!("`{side}` has no `{k}`"));
        if field("format")?.as_str() != Some(MAGIC.trim_start_matches("# ")) {
            return Err(format!(
                "`{side}` is not of a sweep file (its `format` is not `{}`)",
                MAGIC.trim_start_matches("# ")
            ));
        }
        let text = |k: &str| -> Result<&str, String> {
            field(k)?
                .as_str()
                .ok_or_else(|| format!("`{side}`: `{k}` is not text"))
        };
        Ok(Study {
            signature: text("study")?.to_string(),
            grid: (field("grid_designs")?.as_u64())
                .ok_or_else(|| format!("`{side}`: `grid_designs` is not a count"))?,
            shard: Shard::parse(text("shard")?).map_err(|_| format!("`{side}`: a bad `shard`"))?,
        })
    }
}

/// A sweep file's column names (no newline).
pub fn columns(problem: &Problem) -> String {
    let mut h = String::new();
    h.push_str("index");
    for v in &problem.vars {
        let _ = write!(h, ",{} [SI]", v.name);
    }
    h.push_str(",feasible,objective,eta_EE,E_in [J],E_out [J],miss_rms [m/s]");
    for l in &problem.limits {
        let _ = write!(h, ",{}", l.text.replace(',', ";"));
    }
    h.push_str(",status");
    h
}

/// One result row (no newline).
pub fn row(index: u64, e: &Evaluation) -> String {
    let mut r = index.to_string();
    for v in &e.design {
        let _ = write!(r, ",{v}");
    }
    let status = match (&e.refused, &e.failure, e.violations.is_empty()) {
        (Some(r), ..) => format!("refused: {r}"),
        (None, Some(f), _) => format!("failed: {f}"),
        (None, None, true) => "ok".to_string(),
        (None, None, false) => format!("infeasible: {}", e.violations.join("; ")),
    };
    let _ = write!(
        r,
        ",{},{},{},{},{},{}",
        e.feasible() as u8,
        e.objective,
        e.eta,
        e.e_in,
        e.e_out,
        e.miss_rms
    );
    for v in &e.limit_values {
        let _ = write!(r, ",{v}");
    }
    let status: String = status
        .chars()
        .map(|c| {
            if matches!(c, ',' | '\n' | '\r') {
                ';'
            } else {
                c
            }
        })
        .collect();
    let _ = write!(r, ",{status}");
    r
}

/// Told after every design: (designs done in this run, designs this run does); returns
/// whether to go on. A sweep stopped so keeps its rows in the `.partial` file.
pub type OnDesign = std::sync::Arc<dyn Fn(u64, u64) -> bool + Send + Sync>;

pub struct Options {
    pub out: String,
    pub resume: bool,
    pub shard: Shard,
    /// Print a progress line at most this often when stderr is not a terminal.
    pub log_every: Duration,
    /// The caller's own progress report (the Python package's callback), which replaces
    /// the bar and the lines on stderr.
    pub on_design: Option<OnDesign>,
    /// Set by the caller to stop the sweep (Python's Ctrl-C): no design starts after it.
    pub stop: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
}

pub struct Summary {
    /// Designs simulated in this run, and those found already done.
    pub simulated: usize,
    pub resumed: usize,
    pub wall: f64,
    /// The best feasible rows: (objective, index, row).
    pub best: Vec<(f64, u64, String)>,
    pub feasible: usize,
    /// Rows the model's requirements refused (never simulated).
    pub refused: usize,
    pub total: usize,
}

/// The most designs a sweep sets out to simulate.
const MAX_GRID: f64 = 1e9;

/// Whether row `r`, of index `i`, is a design of this grid and shard: the index within
/// both, and the design values those of the index.
fn belongs(problem: &Problem, shard: Shard, i: u64, r: &str) -> bool {
    if i >= problem.grid_len() || i % shard.n != shard.k {
        return false;
    }
    let want = problem.grid_point(i);
    let values: Vec<&str> = r.split(',').skip(1).take(want.len()).collect();
    values.len() == want.len()
        && (values.iter().zip(&want)).all(|(v, w)| v.parse::<f64>().is_ok_and(|v| v == *w))
}

fn partial_path(out: &str) -> String {
    format!("{out}.partial")
}

/// Run (this shard of) the grid.
pub fn run(
    ev: &Evaluator,
    signature: &str,
    o: &Options,
    pool: &rayon::ThreadPool,
) -> Result<Summary, String> {
    let problem = ev.problem;
    // Refused before any file is touched: a grid that cannot finish would fill memory
    // or run for years, and leave a `.partial` that blocks the next run.
    let size = problem.grid_size();
    if size > MAX_GRID {
        return Err(format!(
            "the grid has {size:.3e} designs, more than the {MAX_GRID:.0e} a sweep takes (at 1,000 designs a second, {:.0} days): widen the steps or narrow the ranges",
            size / 1000.0 / 86400.0
        ));
    }
    foreign_sidecar(&o.out)?;
    let study = Study {
        signature: signature.to_string(),
        grid: problem.grid_len(),
        shard: o.shard,
    };
    let columns = columns(problem);
    let head = format!("{}{columns}\n", study.lines());
    let partial = partial_path(&o.out);
    let mut done: HashSet<u64> = HashSet::new();
    if std::path::Path::new(&partial).exists() {
        if !o.resume {
            return Err(format!(
                "`{partial}` holds an interrupted sweep: add --resume to go on with it, or delete it"
            ));
        }
        let text = std::fs::read_to_string(&partial)
            .map_err(|e| format!("cannot read `{partial}`: {e}"))?;
        let (s, c, rows) = split(&text, &partial)?;
        if (s, c) != (study.clone(), columns.clone()) {
            return Err(format!(
                "`{partial}` is a sweep of another study or shard: its header differs; delete it or pick another -o"
            ));
        }
        // Keep the complete rows only (a run killed mid-write leaves half a line), and
        // only those of this grid and shard whose design is the one their index names: a
        // row from elsewhere would stand in for a design never simulated.
        let mut kept = head.clone();
        for (line, (i, r)) in rows.into_iter().enumerate() {
            if !belongs(problem, o.shard, i, &r) {
                return Err(format!(
                    "`{partial}`: its data row {} (index {i}) is no design of this grid and shard, or its values are not those of its index; delete the file to start again",
                    line + 1
                ));
            }
            if done.insert(i) {
                kept.push_str(&r);
                kept.push('\n');
            }
        }
        std::fs::write(&partial, kept).map_err(|e| format!("cannot write `{partial}`: {e}"))?;
    } else {
        if std::path::Path::new(&o.out).exists() && o.resume {
            return Err(format!(
                "`{}` is already complete; nothing to resume",
                o.out
            ));
        }
        std::fs::write(&partial, &head).map_err(|e| format!("cannot write `{partial}`: {e}"))?;
    }
    let total = problem.grid_len();
    // Streamed, not collected: the shard's indices not yet done.
    let shard_len = total.saturating_sub(o.shard.k).div_ceil(o.shard.n);
    let todo_len = shard_len - done.len() as u64;
    let todo = (o.shard.k..total)
        .step_by(o.shard.n as usize)
        .filter(|i| !done.contains(i));
    let file = std::fs::OpenOptions::new()
        .append(true)
        .open(&partial)
        .map_err(|e| format!("cannot open `{partial}`: {e}"))?;
    let writer = Mutex::new(std::io::BufWriter::new(file));
    let progress = Progress::new(
        todo_len,
        done.len() as u64,
        o.log_every,
        o.on_design.clone(),
    );
    let failed_write: Mutex<Option<String>> = Mutex::new(None);
    let start = Instant::now();
    let stopped = o.stop.clone().unwrap_or_default();
    pool.install(|| {
        todo.par_bridge().for_each(|i| {
            if stopped.load(std::sync::atomic::Ordering::Relaxed) {
                return;
            }
            let e = ev.evaluate(&problem.grid_point(i), false, false);
            let line = row(i, &e);
            let mut w = writer.lock().unwrap_or_else(|p| p.into_inner());
            if let Err(err) = writeln!(w, "{line}").and_then(|()| w.flush()) {
                *failed_write.lock().unwrap_or_else(|p| p.into_inner()) =
                    Some(format!("cannot write `{partial}`: {err}"));
            }
            drop(w);
            if !progress.inc() {
                stopped.store(true, std::sync::atomic::Ordering::Relaxed);
            }
        })
    });
    progress.finish();
    if let Some(e) = failed_write.into_inner().unwrap_or(None) {
        return Err(e);
    }
    if stopped.load(std::sync::atomic::Ordering::Relaxed) {
        return Err(format!(
            "the sweep was stopped by its caller: `{partial}` holds the designs done; resume to go on"
        ));
    }
    drop(writer);
    let wall = start.elapsed().as_secs_f64();
    // Sorted by index: the same bytes whatever the number of threads or interruptions.
    let text =
        std::fs::read_to_string(&partial).map_err(|e| format!("cannot read `{partial}`: {e}"))?;
    let (_, _, rows) = split(&text, &partial)?;
    let sorted: BTreeMap<u64, String> = rows.into_iter().collect();
    write_table(&o.out, &study, &columns, &sorted)?;
    let _ = std::fs::remove_file(&partial);
    let (best, feasible) = best_rows(&sorted, problem.vars.len(), BEST);
    Ok(Summary {
        simulated: todo_len as usize,
        resumed: done.len(),
        wall,
        best,
        feasible,
        refused: (sorted.values())
            .filter(|r| {
                r.rsplit(',')
                    .next()
                    .is_some_and(|s| s.starts_with("refused: "))
            })
            .count(),
        total: sorted.len(),
    })
}

/// Where a sweep file's study is said: `OUT.json`.
pub fn sidecar(out: &str) -> String {
    format!("{out}.json")
}

/// `OUT.json` refused where it is there and not shhs's (`files::refuse_foreign_sidecar`);
/// nothing is written beside a device.
fn foreign_sidecar(out: &str) -> Result<(), String> {
    if !crate::output::is_regular(out) {
        return Ok(());
    }
    crate::files::refuse_foreign_sidecar(&sidecar(out), out).map_err(|e| e.to_string())
}

/// Write a sweep's file: the table (columns, rows by index) to `out`, its study to
/// `out.json` (nothing there when `out` is a device, as `-o /dev/stdout`).
fn write_table(
    out: &str,
    study: &Study,
    columns: &str,
    rows: &BTreeMap<u64, String>,
) -> Result<(), String> {
    let mut text = format!("{columns}\n");
    for r in rows.values() {
        text.push_str(r);
        text.push('\n');
    }
    crate::output::write(out, &text)?;
    if crate::output::is_regular(out) {
        crate::output::write(&sidecar(out), &format!("{:#}\n", study.json()))?;
    }
    Ok(())
}

/// A sweep file's study, its column names and its complete rows by index: the study from
/// its own `#` lines for a `.partial` (or a file of an earlier version, which carried them
/// inline), else from its `OUT.json`.
fn split(text: &str, path: &str) -> Result<(Study, String, Vec<(u64, String)>), String> {
    // A file that went through an editor or another system may end its lines CRLF.
    let mut lines = text.split_inclusive('\n');
    let mut line = || {
        (lines.next())
            .map(|l| l.trim_end_matches(['\n', '\r']).to_string())
            .ok_or_else(|| format!("`{path}` is not a sweep file (its header is cut short)"))
    };
    let study = if text.starts_with(MAGIC) {
        let head: Vec<String> = (0..4).map(|_| line()).collect::<Result<_, _>>()?;
        Study::parse(&head.iter().map(String::as_str).collect::<Vec<_>>(), path)?
    } else {
        let side = sidecar(path);
        let meta = std::fs::read_to_string(&side).map_err(|e| {
            format!("cannot read `{side}`, which says what study `{path}` is of: {e}")
        })?;
        let meta: serde_json::Value = serde_json::from_str(&meta)
            .map_err(|e| format!("`{side}` is not a sweep's JSON: {e}"))?;
        Study::from_json(&meta, &side)?
    };
    let columns = line()?;
    drop(line);
    let width = columns.split(',').count();
    let mut rows = Vec::new();
    for l in lines {
        let Some(body) = l.strip_suffix('\n') else {
            continue; // a half-written last line
        };
        let body = body.strip_suffix('\r').unwrap_or(body);
        if body.split(',').count() != width {
            continue;
        }
        if let Some(Ok(i)) = body.split(',').next().map(str::parse::<u64>) {
            rows.push((i, body.to_string()));
        }
    }
    Ok((study, columns, rows))
}

/// How many of the best feasible rows a sweep and a merge list (and `--verify` may
/// simulate again as written).
pub const BEST: usize = 10;

/// The `keep` best feasible rows (lowest objective) and the number of feasible rows.
fn best_rows(
    rows: &BTreeMap<u64, String>,
    nvars: usize,
    keep: usize,
) -> (Vec<(f64, u64, String)>, usize) {
    let mut feasible: Vec<(f64, u64, String)> = rows
        .iter()
        .filter_map(|(i, r)| {
            let f: Vec<&str> = r.split(',').collect();
            let ok = f.get(1 + nvars) == Some(&"1");
            let obj: f64 = f.get(2 + nvars)?.parse().ok()?;
            (ok && obj.is_finite()).then(|| (obj, *i, r.clone()))
        })
        .collect();
    let n = feasible.len();
    feasible.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    feasible.truncate(keep);
    (feasible, n)
}

/// Join shard files into the file one run of the whole grid writes.
pub fn merge(inputs: &[String], out: &str) -> Result<(usize, Vec<(f64, u64, String)>), String> {
    if let Some(same) = inputs.iter().find(|i| {
        matches!((std::fs::canonicalize(i), std::fs::canonicalize(out)), (Ok(a), Ok(b)) if a == b)
    }) {
        return Err(format!(
            "`{out}` is the input `{same}`: write the merged file elsewhere"
        ));
    }
    let side = sidecar(out);
    foreign_sidecar(out)?;
    if let Some(same) =
        (inputs.iter()).find(|i| std::path::Path::new(i) == std::path::Path::new(&side))
    {
        return Err(format!(
            "`{same}` is where `{out}`'s study is written: write the merged file elsewhere"
        ));
    }
    // The first file's study and columns; every other file's must be the same but for
    // its shard.
    let mut first: Option<(Study, String)> = None;
    let mut rows: BTreeMap<u64, String> = BTreeMap::new();
    for path in inputs {
        let text =
            std::fs::read_to_string(path).map_err(|e| format!("cannot read `{path}`: {e}"))?;
        let (study, columns, r) = split(&text, path)?;
        match &first {
            None => first = Some((study, columns)),
            Some((s, c))
                if (&s.signature, s.grid, c) != (&study.signature, study.grid, &columns) =>
            {
                return Err(format!(
                    "`{path}` is a sweep of another study than `{}`",
                    inputs[0]
                ))
            }
            _ => {}
        }
        for (i, line) in r {
            if let Some(old) = rows.get(&i) {
                if *old != line {
                    return Err(format!(
                        "design {i} has two different results (in `{path}` and an earlier file)"
                    ));
                }
            }
            rows.insert(i, line);
        }
    }
    let Some((study, columns)) = first else {
        return Err("give the shard files to merge".into());
    };
    let total = study.grid;
    let missing = total.saturating_sub(rows.len() as u64);
    if missing > 0 {
        let first: Vec<String> = (0..total)
            .filter(|i| !rows.contains_key(i))
            .take(5)
            .map(|i| i.to_string())
            .collect();
        return Err(format!(
            "{missing} of {total} designs are in none of the files (the first: {}); run or resume the missing shards first",
            first.join(", ")
        ));
    }
    let whole = Study {
        shard: Shard::WHOLE,
        ..study
    };
    write_table(out, &whole, &columns, &rows)?;
    // Columns: index, the variables, `feasible`, …
    let nvars = columns
        .split(',')
        .position(|c| c == "feasible")
        .map_or(0, |p| p - 1);
    let (best, _) = best_rows(&rows, nvars, BEST);
    Ok((rows.len(), best))
}

/// A progress bar on a terminal; otherwise a line now and then (cluster logs).
struct Progress {
    bar: Option<indicatif::ProgressBar>,
    on_design: Option<OnDesign>,
    done: std::sync::atomic::AtomicU64,
    len: u64,
    start: Instant,
    last: Mutex<Instant>,
    every: Duration,
}

impl Progress {
    fn new(len: u64, resumed: u64, every: Duration, on_design: Option<OnDesign>) -> Progress {
        use std::io::IsTerminal;
        let bar = (on_design.is_none() && std::io::stderr().is_terminal()).then(|| {
            let b = indicatif::ProgressBar::new(len);
            b.set_style(
                indicatif::ProgressStyle::with_template(
                    "sweep {bar:40} {pos}/{len} designs, {per_sec}, ETA {eta}",
                )
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            b
        });
        if resumed > 0 {
            eprintln!("sweep: {resumed} designs already done, {len} to go");
        }
        Progress {
            bar,
            on_design,
            done: Default::default(),
            len,
            start: Instant::now(),
            last: Mutex::new(Instant::now()),
            every,
        }
    }

    /// One more design done; whether to go on.
    fn inc(&self) -> bool {
        let n = self.done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
        if let Some(f) = &self.on_design {
            return f(n, self.len);
        }
        if let Some(b) = &self.bar {
            b.inc(1);
            return true;
        }
        let mut last = self.last.lock().unwrap_or_else(|p| p.into_inner());
        if last.elapsed() >= self.every || n == self.len {
            *last = Instant::now();
            let t = self.start.elapsed().as_secs_f64();
            let rate = n as f64 / t.max(1e-9);
            let eta = (self.len - n) as f64 / rate.max(1e-9);
            eprintln!(
                "sweep: {n}/{} designs, {rate:.2} designs/s, ETA {}",
                self.len,
                duration(eta)
            );
        }
        true
    }

    fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}

/// `1h 02m`, `3m 05s`, `12s`.
pub fn duration(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    match s {
        0..60 => format!("{s}s"),
        60..3600 => format!("{}m {:02}s", s / 60, s % 60),
        _ => format!("{}h {:02}m", s / 3600, (s % 3600) / 60),
    }
}
