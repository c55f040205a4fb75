//! Project automation, in matklad's cargo-xtask style: `cargo xtask reproduce-paper` re-runs the
//! thesis experiments and writes `report.md`, one JSON file per experiment and SVG figures.

mod byo_mdp;
mod experiments;
mod plot;
mod report;

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context as _, Result, bail};

use crate::experiments::Context;

const USAGE: &str = "\
cargo xtask: project automation for large-scale-ioc

USAGE:
    cargo xtask reproduce-paper [--quick] [--only EXP,...] [--out DIR] [--datasets DIR] [--char-data DIR]
                                [--statsbomb DIR] [--metrica DIR] [--cad120 DIR] [--wam DIR]
    cargo xtask infer --mdp FILE --theta FILE [--method exact|softstar|softvi|beam] [...]
    cargo xtask learn --mdp FILE [--method exact|softstar|beam] [--epochs N] [...]
    cargo xtask help

infer and learn run on your own MDP file (docs/mdp-format.md); see `cargo xtask infer --help`
and `cargo xtask learn --help`.

reproduce-paper re-runs the thesis experiments and writes DIR/report.md (each thesis number
beside ours), DIR/<experiment>.json (machine-readable numbers) and SVG figures.

OPTIONS:
    --quick           small instances and short time caps (CI-sized: minutes)
    --only EXP,...    run only these experiments (comma-separated; repeatable)
    --out DIR         output directory [default: <workspace>/results]
    --datasets DIR    dataset root [default: $IOC_DATASETS, else <workspace>/../shared/datasets
                      if it exists, else <workspace>/datasets]
    --char-data DIR   an Omniglot alphabet folder for the char experiment
                      [default: <datasets>/omniglot-latin]
    --statsbomb DIR   StatsBomb open-data events for the soccer experiment: a folder of
                      <match_id>.json files, or one with events/ [default: <datasets>/statsbomb]
    --metrica DIR     Metrica sample games (Sample_Game_N/ folders) for the soccer experiment
                      [default: <datasets>/metrica]; give either or both
    --cad120 DIR      a CAD-120 folder (Subject<N>_annotations/ side by side) for the cad120
                      experiment [default: none: the seeded simulator generates the data]
    --wam DIR         recorded WAM demonstrations for the wam experiment: a wam-dataset/1
                      folder (dataset.json) or task folders approach-right/, approach-left/,
                      can-moving/ of <name>.json + <name>.csv pairs [default: none: the
                      seeded demonstrators generate them]
    -h, --help        print this help
";

/// Parsed `reproduce-paper` options.
#[derive(Debug, Default)]
struct ReproduceArgs {
    quick: bool,
    only: Vec<String>,
    out: Option<PathBuf>,
    datasets: Option<PathBuf>,
    char_data: Option<PathBuf>,
    statsbomb: Option<PathBuf>,
    metrica: Option<PathBuf>,
    cad120: Option<PathBuf>,
    wam: Option<PathBuf>,
}

/// The workspace root (the parent of this crate's manifest directory).
fn workspace_root() -> PathBuf {
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR"));
    manifest.parent().unwrap_or(manifest).to_path_buf()
}

/// Takes the value of `--flag VALUE` or `--flag=VALUE`.
fn flag_value(
    flag: &str,
    inline: Option<&str>,
    rest: &mut impl Iterator<Item = String>,
) -> Result<String> {
    match inline {
        Some(v) => Ok(v.to_owned()),
        None => rest
            .next()
            .with_context(|| format!("`{flag}` needs a value (see `cargo xtask --help`)")),
    }
}

fn parse_reproduce(args: impl IntoIterator<Item = String>) -> Result<Option<ReproduceArgs>> {
    let mut out = ReproduceArgs::default();
    let mut it = args.into_iter();
    while let Some(arg) = it.next() {
        let (name, inline) = match arg.split_once('=') {
            Some((n, v)) if n.starts_with("--") => (n.to_owned(), Some(v.to_owned())),
            _ => (arg.clone(), None),
        };
        match name.as_str() {
            "-h" | "--help" => return Ok(None),
            "--quick" => out.quick = true,
            "--only" => {
                let v = flag_value(&name, inline.as_deref(), &mut it)?;
                out.only.extend(
                    v.split(',')
                        .map(str::trim)
                        .filter(|s| !s.is_empty())
                        .map(str::to_owned),
                );
            }
            "--out" => out.out = Some(flag_value(&name, inline.as_deref(), &mut it)?.into()),
            "--datasets" => {
                out.datasets = Some(flag_value(&name, inline.as_deref(), &mut it)?.into());
            }
            "--char-data" => {
                out.char_data = Some(flag_value(&name, inline.as_deref(), &mut it)?.into());
            }
            "--statsbomb" => {
                out.statsbomb = Some(flag_value(&name, inline.as_deref(), &mut it)?.into());
            }
            "--metrica" => {
                out.metrica = Some(flag_value(&name, inline.as_deref(), &mut it)?.into());
            }
            "--cad120" => {
                out.cad120 = Some(flag_value(&name, inline.as_deref(), &mut it)?.into());
            }
            "--wam" => {
                out.wam = Some(flag_value(&name, inline.as_deref(), &mut it)?.into());
            }
            other => {
                bail!("unknown argument `{other}` for reproduce-paper (see `cargo xtask --help`)")
            }
        }
    }
    Ok(Some(out))
}

/// Dataset root: `--datasets`, else `$IOC_DATASETS`, else `../shared/datasets` relative to the
/// workspace root when it exists, else `datasets/` in the workspace (DESIGN.md section 4).
fn resolve_datasets(flag: Option<PathBuf>) -> PathBuf {
    if let Some(dir) = flag {
        return dir;
    }
    if let Some(dir) = std::env::var_os("IOC_DATASETS").filter(|v| !v.is_empty()) {
        return PathBuf::from(dir);
    }
    let root = workspace_root();
    let shared = root.join("..").join("shared").join("datasets");
    if shared.is_dir() {
        shared.canonicalize().unwrap_or(shared)
    } else {
        root.join("datasets")
    }
}

fn reproduce_paper(args: ReproduceArgs) -> Result<bool> {
    let registry = experiments::registry();
    let selected = experiments::select(&registry, &args.only)?;
    let out_dir = args.out.unwrap_or_else(|| workspace_root().join("results"));
    std::fs::create_dir_all(&out_dir)
        .with_context(|| format!("creating output directory {}", out_dir.display()))?;
    let mut ctx = Context::new(args.quick, out_dir, resolve_datasets(args.datasets));
    ctx.char_data = args.char_data;
    ctx.statsbomb = args.statsbomb;
    ctx.metrica = args.metrica;
    ctx.cad120 = args.cad120;
    ctx.wam = args.wam;
    report::run_all(&ctx, &selected)
}

fn run() -> Result<bool> {
    let mut args = std::env::args().skip(1);
    let Some(command) = args.next() else {
        print!("{USAGE}");
        return Ok(true);
    };
    match command.as_str() {
        "reproduce-paper" => {
            if let Some(parsed) = parse_reproduce(args)? {
                reproduce_paper(parsed)
            } else {
                print!("{USAGE}");
                Ok(true)
            }
        }
        "infer" => {
            if let Some(parsed) = byo_mdp::parse_infer(args)? {
                byo_mdp::infer(&parsed)
            } else {
                print!("{}", byo_mdp::INFER_USAGE);
                Ok(true)
            }
        }
        "learn" => {
            if let Some(parsed) = byo_mdp::parse_learn(args)? {
                byo_mdp::learn(&parsed)
            } else {
                print!("{}", byo_mdp::LEARN_USAGE);
                Ok(true)
            }
        }
        "help" | "-h" | "--help" => {
            print!("{USAGE}");
            Ok(true)
        }
        other => bail!(
            "unknown command `{other}`; available: reproduce-paper, infer, learn (see `cargo xtask --help`)"
        ),
    }
}

fn main() -> ExitCode {
    match run() {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::FAILURE,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(args: &[&str]) -> Result<Option<ReproduceArgs>> {
        parse_reproduce(args.iter().map(|s| (*s).to_owned()))
    }

    #[test]
    fn parses_flags() {
        let a = parse(&[
            "--quick",
            "--only",
            "synthetic, other",
            "--out=x",
            "--datasets",
            "d",
        ])
        .expect("valid")
        .expect("not help");
        assert!(a.quick);
        assert_eq!(a.only, ["synthetic", "other"]);
        assert_eq!(a.out, Some(PathBuf::from("x")));
        assert_eq!(a.datasets, Some(PathBuf::from("d")));
        assert!(parse(&["--help"]).expect("valid").is_none());
        assert!(parse(&["--bogus"]).is_err());
        assert!(parse(&["--out"]).is_err());
    }

    #[test]
    fn datasets_flag_wins() {
        assert_eq!(resolve_datasets(Some("/x".into())), PathBuf::from("/x"));
    }
}
