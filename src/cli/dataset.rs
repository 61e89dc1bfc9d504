//! The dataset commands: `import-voxsim`, `export-voxsim`, `cca` and `fingerprint`.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

use stackplay::analysis::cca::{CcaTable, cca_table};
use stackplay::dataset::Dataset;
use stackplay::dataset::voxsim::{ExportLayout, export_voxsim, import_voxsim_to};

/// `import-voxsim <dir> --prefix P --out <dataset>`: read VoxSim CSVs into a dataset.
#[derive(Debug, Clone, Args)]
pub struct ImportVoxsimArgs {
    /// Directory holding `<prefix>-2cubes.csv`, `<prefix>-cube_sphere.csv`, ... (or
    /// `<prefix>-cube_egg-<settings>.csv`, ...), each in the 2021 layout or BabyVW's later one
    pub dir: PathBuf,
    /// File name prefix, e.g. 122521.
    #[arg(long)]
    pub prefix: String,
    /// Dataset directory to write.
    #[arg(long)]
    pub out: PathBuf,
}

/// Imports VoxSim files and prints what was written.
pub fn run_import_voxsim(args: &ImportVoxsimArgs) -> Result<()> {
    super::check_out(&args.out, &[&args.dir])?;
    let ds = import_voxsim_to(&args.dir, &args.prefix, &args.out)?;
    println!("wrote dataset {}", args.out.display());
    for o in &ds.objects {
        println!(
            "  {:<12} type {}  {:>5} rows  {:>4} episodes",
            o.name,
            o.type_id,
            o.records.len(),
            o.episode_count()
        );
    }
    Ok(())
}

/// `export-voxsim --dataset <dir> --prefix P --out <dir> [--layout original|later]`: write
/// the VoxSim files back.
#[derive(Debug, Clone, Args)]
pub struct ExportVoxsimArgs {
    /// Dataset directory to read.
    #[arg(long)]
    pub dataset: PathBuf,
    /// File name prefix of the written files.
    #[arg(long)]
    pub prefix: String,
    /// Directory to write `<prefix>-*.csv` into.
    #[arg(long)]
    pub out: PathBuf,
    /// original: the 2021 files (no header, 28 columns); later: BabyVW's
    /// `StackingAgent.WriteOutSample` files (a header, 41 columns).
    #[arg(long, value_enum, default_value = "original")]
    pub layout: ExportLayout,
}

/// Exports a dataset in the VoxSim layout.
pub fn run_export_voxsim(args: &ExportVoxsimArgs) -> Result<()> {
    super::check_out(&args.out, &[&args.dataset])?;
    let ds = Dataset::load(&args.dataset)?;
    for p in export_voxsim(&ds, &args.prefix, &args.out, args.layout)? {
        println!("wrote {}", p.display());
    }
    Ok(())
}

/// `cca --dataset <dir> [--rows 1000] [--components 1|2] [--json]`.
#[derive(Debug, Clone, Args)]
pub struct CcaArgs {
    /// Dataset directory.
    #[arg(long)]
    pub dataset: PathBuf,
    /// Padded rows per object (the first ones).
    #[arg(long, default_value_t = 1000)]
    pub rows: usize,
    /// 1: first canonical correlation; 2: also the second.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u8).range(1..=2))]
    pub components: u8,
    /// Print JSON `{"objects", "first", "second"}`.
    #[arg(long)]
    pub json: bool,
}

fn format_matrix(out: &mut String, title: &str, names: &[String], m: &[Vec<f64>]) {
    let w = names.iter().map(String::len).max().unwrap_or(5).max(6);
    let _ = writeln!(out, "{title}");
    let _ = write!(out, "{:w$}", "");
    for n in names {
        let _ = write!(out, " {n:>w$}");
    }
    out.push('\n');
    for (n, row) in names.iter().zip(m) {
        let _ = write!(out, "{n:w$}");
        for v in row {
            let _ = write!(out, " {v:>w$.3}");
        }
        out.push('\n');
    }
}

/// Human-readable CCA table(s).
pub fn format_cca(t: &CcaTable) -> String {
    let mut s = String::new();
    format_matrix(&mut s, "first canonical correlation", &t.objects, &t.first);
    if let Some(second) = &t.second {
        s.push('\n');
        format_matrix(&mut s, "second canonical correlation", &t.objects, second);
    }
    s
}

/// Prints the pairwise CCA table.
pub fn run_cca(args: &CcaArgs) -> Result<()> {
    let ds = Dataset::load(&args.dataset)?;
    let t = cca_table(&ds, args.rows, usize::from(args.components))?;
    if args.json {
        println!("{}", serde_json::to_string(&t)?);
    } else {
        print!("{}", format_cca(&t));
    }
    Ok(())
}

/// `fingerprint --dataset D [--reference R] [--objects a,b] [--json]`.
#[derive(Debug, Clone, Args)]
pub struct FingerprintArgs {
    /// The dataset to describe.
    #[arg(long)]
    pub dataset: PathBuf,
    /// A dataset to compare with (e.g. imported VoxSim logs); objects match by name, else kind.
    #[arg(long)]
    pub reference: Option<PathBuf>,
    /// Objects to describe [default: all].
    #[arg(long, value_delimiter = ',')]
    pub objects: Vec<String>,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

/// Prints the behavioural fingerprint (and the distance to the reference).
pub fn run_fingerprint(args: &FingerprintArgs) -> Result<()> {
    use stackplay::analysis::fingerprint::{ObjectFingerprint, fingerprint};
    let ds = Dataset::load(&args.dataset)?;
    let reference = args.reference.as_deref().map(Dataset::load).transpose()?;
    let label = args.dataset.display().to_string();
    let ref_label = args
        .reference
        .as_ref()
        .map(|p| p.display().to_string())
        .unwrap_or_default();
    let fp = fingerprint(
        (&ds, &label),
        &args.objects,
        reference.as_ref().map(|r| (r, ref_label.as_str())),
    )?;
    if args.json {
        println!("{}", serde_json::to_string(&fp)?);
        return Ok(());
    }
    let line = |name: &str, f: &ObjectFingerprint| {
        format!(
            "{name:<12} {:>8.1} {:>6.2} {:>6.2} {:>6.2} {:>8.2} {:>9.2} {:>8.1}",
            f.episodes_per_1000,
            f.first_attempt.stacked,
            f.first_attempt.fell,
            f.first_attempt.missed,
            f.episode_success,
            f.mean_attempts,
            f.mean_episode_reward
        )
    };
    println!(
        "{:<12} {:>8} {:>6} {:>6} {:>6} {:>8} {:>9} {:>8}   first attempt: stacked/fell/missed",
        "object", "ep/1000", "stack", "fell", "miss", "success", "attempts", "reward"
    );
    for (name, f) in &fp.objects {
        println!("{}", line(name, f));
        if let (Some(m), Some(r), Some(d)) = (&fp.matched, &fp.reference, &fp.distance)
            && let (Some(rn), Some(dist)) = (m.get(name), d.get(name))
            && let Some(rf) = r.get(rn)
        {
            println!("{}", line(&format!("  ref {rn}"), rf));
            println!(
                "  KS over the 19 features: max {:.3}, mean {:.3}",
                dist.ks_max, dist.ks_mean
            );
        }
    }
    Ok(())
}
