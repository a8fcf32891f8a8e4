//! `chassis-sweep`: runs a grid of closed-loop scenarios in parallel, one JSON per run.
//!
//! ```text
//! cargo run --release -p report --bin chassis-sweep -- run configs/sweeps/default.toml --out target/sweep
//! chassis-sweep run GRID --out DIR [--shard I/N] [--jobs J]   # run (a shard of) the grid
//! chassis-sweep list GRID [--shard I/N]                       # print the run keys, run nothing
//! chassis-sweep index GRID --out DIR                          # index the results of all shards
//! ```
//!
//! `run` writes `DIR/runs/<key>.json` per run, then `DIR/index.json` and `DIR/summary.csv`
//! (or `index-shard-I-of-N.json` / `summary-shard-I-of-N.csv` for a shard). `--shard I/N`
//! runs the points whose grid index `mod N == I`, so the tasks of a scheduler's array job
//! split a grid with nothing to coordinate them, e.g. with Slurm:
//! `sbatch --array=0-7 --wrap 'chassis-sweep run GRID --out DIR --shard $SLURM_ARRAY_TASK_ID/8'`,
//! then `chassis-sweep index GRID --out DIR` once all have finished. Progress goes to stderr:
//! a bar on a terminal, a plain line per tenth of the runs otherwise. A run that fails (e.g. a
//! stop that does not complete within the duration) is a result: its record says why, and
//! the run's exit status stays 0 unless `--strict` is given (then 1). Exit status 2: bad
//! arguments, grid or files, or an unwritable output directory; `index` exits 1 while runs
//! are missing.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use anyhow::Context;
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use report::sweep::{Grid, Index, RunRecord, Shard, run_points};

#[derive(Debug, Parser)]
#[command(
    version,
    about = "Run a grid of closed-loop scenarios, one JSON result per run"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the grid (or one shard of it).
    Run {
        /// Grid file (configs/sweeps/*.toml).
        grid: PathBuf,
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
        /// Run only the points with index mod N == I.
        #[arg(long, value_name = "I/N", default_value = "0/1")]
        shard: Shard,
        /// Worker threads (default: one per CPU).
        #[arg(long)]
        jobs: Option<usize>,
        /// Exit with status 1 when any run failed.
        #[arg(long)]
        strict: bool,
    },
    /// Print the run keys of the grid (or of a shard), in grid order.
    List {
        /// Grid file.
        grid: PathBuf,
        /// Only the points with index mod N == I.
        #[arg(long, value_name = "I/N", default_value = "0/1")]
        shard: Shard,
    },
    /// Write index.json and summary.csv from the result files of all shards.
    Index {
        /// Grid file.
        grid: PathBuf,
        /// Output directory the shards wrote to.
        #[arg(long)]
        out: PathBuf,
    },
}

fn main() -> ExitCode {
    match real_main() {
        Ok(code) => code,
        Err(e) => {
            eprintln!("chassis-sweep: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn real_main() -> anyhow::Result<ExitCode> {
    match Cli::parse().command {
        Command::Run {
            grid,
            out,
            shard,
            jobs,
            strict,
        } => run(&grid, &out, shard, jobs, strict),
        Command::List { grid, shard } => {
            let g = Grid::load(&grid)?;
            for p in g.shard(shard) {
                println!("{}\t{}", p.index, p.key);
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Index { grid, out } => {
            let g = Grid::load(&grid)?;
            let index = Index::of_files(&g, &out)?;
            for f in index.write(&out, Shard::ALL)? {
                eprintln!("chassis-sweep: wrote {}", f.display());
            }
            eprintln!(
                "chassis-sweep: {} of {} runs present ({} failed), {} missing",
                index.completed,
                index.runs_in_grid,
                index.failed,
                index.missing.len()
            );
            Ok(if index.missing.is_empty() {
                ExitCode::SUCCESS
            } else {
                ExitCode::FAILURE
            })
        }
    }
}

fn run(
    grid_path: &std::path::Path,
    out: &std::path::Path,
    shard: Shard,
    jobs: Option<usize>,
    strict: bool,
) -> anyhow::Result<ExitCode> {
    let grid = Grid::load(grid_path)?;
    let points = grid.shard(shard);
    let total = points.len();
    eprintln!(
        "chassis-sweep: {}: {} of {} runs (shard {shard})",
        grid.file.name,
        total,
        grid.points.len()
    );
    let tty = std::io::stderr().is_terminal();
    let bar = ProgressBar::with_draw_target(
        Some(total as u64),
        if tty {
            ProgressDrawTarget::stderr()
        } else {
            ProgressDrawTarget::hidden()
        },
    );
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{wide_bar}] {pos}/{len} runs, eta {eta} {msg}",
        )
        .context("progress template")?
        .progress_chars("=> "),
    );
    let done = AtomicUsize::new(0);
    let failed = AtomicUsize::new(0);
    let started = Instant::now();
    let on_done = |r: &RunRecord| {
        if r.error.is_some() {
            let f = failed.fetch_add(1, Ordering::Relaxed) + 1;
            bar.set_message(format!("({f} failed)"));
        }
        let n = done.fetch_add(1, Ordering::Relaxed) + 1;
        bar.inc(1);
        // Plain progress: a line at every tenth of the runs.
        if !tty && (n * 10 / total.max(1) != (n - 1) * 10 / total.max(1) || n == total) {
            eprintln!(
                "chassis-sweep: {n}/{total} runs done, {} failed, {:.1} s",
                failed.load(Ordering::Relaxed),
                started.elapsed().as_secs_f64()
            );
        }
    };
    let mut pool = rayon::ThreadPoolBuilder::new();
    if let Some(j) = jobs {
        pool = pool.num_threads(j.max(1));
    }
    let pool = pool.build().context("thread pool")?;
    let threads = pool.current_num_threads();
    let records = pool.install(|| run_points(&grid, &points, out, &on_done))?;
    bar.finish_and_clear();
    let index = Index::of_records(&grid, shard, &records);
    let files = index.write(out, shard)?;
    let wall = started.elapsed().as_secs_f64();
    eprintln!(
        "chassis-sweep: {} runs in {wall:.1} s on {threads} threads, {} failed; index {}",
        records.len(),
        index.failed,
        files[0].display()
    );
    for r in records.iter().filter(|r| r.error.is_some()) {
        eprintln!(
            "chassis-sweep: failed {}: {}",
            r.point.key,
            r.error.as_deref().unwrap_or_default()
        );
    }
    Ok(if strict && index.failed > 0 {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    })
}
