//! The `tubehex` command line: `mesh` runs the pipeline on a file; `serve` runs the HTTP
//! service. The binary only parses arguments and dispatches to the library.

use anyhow::Context;
use clap::{Parser, Subcommand};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;
use tubehex::io::{MeshFormat, write_mesh_file};
use tubehex::pipeline::{MeshOptions, MeshOutput, Observer, mesh_skeleton, mesh_surface};
use tubehex::skeleton::{ReadOptions, Skeleton, read_skeleton};
use tubehex::surface::{SurfaceFormat, TriangleSurface, read_surface};

/// mimalloc keeps the large flat buffers a job allocates and frees (glibc returns them to
/// the kernel, and every job pays the page faults again).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

#[derive(Parser)]
#[command(
    name = "tubehex",
    version,
    about = "Pure hexahedral meshes of tubular shapes from their skeleton"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Mesh a skeleton file (.json, .skel, .cg, .cgr, .graph) or a closed surface (.off, .obj,
    /// .stl, .ply), whose skeleton is then extracted.
    Mesh(MeshArgs),
    /// Run the HTTP service (jobs API); works with no arguments.
    Serve(tubehex::service::ServeArgs),
}

#[derive(clap::Args)]
struct MeshArgs {
    /// The skeleton file, or a surface file (its skeleton is extracted).
    input: PathBuf,
    /// With a skeleton input: fit the mesh to this surface instead of the skeleton's tube.
    #[arg(long, value_name = "FILE")]
    surface: Option<PathBuf>,
    /// Save the skeleton the mesh was built from (extracted, for a surface) as JSON here.
    #[arg(long, value_name = "FILE")]
    save_skeleton: Option<PathBuf>,
    /// Output mesh; the format follows the extension (.vtu, .vtk, .msh, .mesh, .inp).
    #[arg(short, long, default_value = "out.vtu")]
    output: PathBuf,
    /// Write the run's report (counts, quality, branching points, timings) as JSON here.
    #[arg(long)]
    report: Option<PathBuf>,
    /// Radius for vertices whose file gives none.
    #[arg(long)]
    radius: Option<f64>,
    /// All pipeline options as JSON (the API's `options` object); the flags below override it.
    #[arg(long, value_name = "FILE")]
    options: Option<PathBuf>,
    /// Target edge length of the resampled skeleton, in units of the local radius [default: 1].
    #[arg(long)]
    sampling: Option<f64>,
    /// Keep the skeleton's own vertices (no resampling).
    #[arg(long)]
    no_resample: bool,
    /// Flatness threshold of the orange-slice case (distance to the plane on the unit sphere)
    /// [default: 0.15].
    #[arg(long)]
    flat_threshold: Option<f64>,
    /// Angle threshold of the cube case, in degrees [default: 30].
    #[arg(long)]
    cube_angle: Option<f64>,
    /// Split branching points with at least this many branches into clusters of lower degree
    /// (0: never) [default: 5].
    #[arg(long, value_name = "DEGREE")]
    split_degree: Option<usize>,
    /// Use the paper's priority (cube, orange slice, sphere partition) instead of keeping the
    /// kind with the best local quality.
    #[arg(long)]
    paper_priority: bool,
    /// Global subdivision levels after the coarse mesh, each 1 → 8 (1 → 27 with
    /// `--subdivision-factor 3`) [default: 1].
    #[arg(long)]
    subdivide: Option<u32>,
    /// Split each hex edge into this many parts per subdivision level: 2 (1 → 8 hexes) or 3
    /// (1 → 27, between one level and two) [default: 2]
    #[arg(long, value_name = "PARTS")]
    subdivision_factor: Option<u32>,
    /// Refine these branches of the input skeleton 3 × 3 × 3 (comma-separated or repeated;
    /// for a surface, of the extracted skeleton `--save-skeleton` writes). Branches are the
    /// paths between vertices of degree ≠ 2, numbered as they are walked: from each such
    /// vertex in vertex order, along its edges in order; then the cycles.
    #[arg(long, value_name = "INDEX", value_delimiter = ',')]
    refine_branch: Vec<u32>,
    /// Refine 3 × 3 × 3 every branch whose hexes would be wider than this (in model units).
    #[arg(long, value_name = "SIZE")]
    max_hex_size: Option<f64>,
    /// Repeat a skeleton run (with degree-3 junctions split from 45°, then at other
    /// densities, then padded before the subdivision) when its minimum scaled Jacobian is
    /// below this, and keep the best (0: never) [default: 0.5 for skeletons, 0 for surfaces].
    #[arg(long, value_name = "MIN")]
    retry_below: Option<f64>,
    /// Surfaces: a mesh farther from the surface than 1.5 % of its bounding-box diagonal (but
    /// within 3 %) is made again one subdivision level finer when that mesh would have at most
    /// this many hexes, and kept when nearer (0: never) [default: 40000].
    #[arg(long, value_name = "HEXES")]
    finer_level_max_hexes: Option<usize>,
    /// No padding layer.
    #[arg(long)]
    no_pad: bool,
    /// Lay the padding layer on the coarse mesh, before the subdivision splits it in two:
    /// half the hexes again, and higher means (dinopet.skel 0.929 → 0.940). Surface jobs do
    /// so unless their options set `padding.before_subdivision`.
    #[arg(long)]
    pad_before_subdivision: bool,
    /// No fitting and no optimization (the coarse mesh, subdivided and padded as asked).
    #[arg(long)]
    no_optimize: bool,
    /// Only the coarse mesh of the paper's sections 3 and 4.2: no subdivision, local
    /// refinement, padding, fitting or optimization.
    #[arg(long)]
    coarse: bool,
    /// Gmsh format version for .msh output.
    #[arg(long, value_parser = ["4.1", "2.2"], default_value = "4.1")]
    msh_version: String,
}

/// Progress bars per stage on a terminal; nothing when piped.
struct Progress {
    bar: Option<indicatif::ProgressBar>,
}

impl Observer for Progress {
    fn stage(&self, name: &'static str, index: usize, count: usize) {
        if let Some(bar) = &self.bar {
            bar.set_length(count as u64);
            bar.set_position(index as u64);
            bar.set_message(name);
        }
    }
}

fn main() -> ExitCode {
    tubehex::allocator::reuse_freed_pages();
    let cli = Cli::parse();
    // `serve` sets up its own logging (text or JSON, --log-format).
    if !matches!(cli.command, Command::Serve(_)) {
        tracing_subscriber::fmt()
            .with_writer(std::io::stderr)
            .with_env_filter(
                tracing_subscriber::EnvFilter::try_from_default_env()
                    .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
            )
            .init();
    }
    let result = match cli.command {
        Command::Mesh(args) => run_mesh(args),
        Command::Serve(args) => tubehex::service::serve(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // One line: the chain of causes, outermost first; a cause that its outer error
            // already quotes (thiserror's "{0}" with #[from]) is not said twice.
            let mut msg = String::new();
            for cause in e.chain() {
                let text = cause.to_string();
                if !msg.ends_with(&text) {
                    if !msg.is_empty() {
                        msg.push_str(": ");
                    }
                    msg.push_str(&text);
                }
            }
            eprintln!("error: {msg}");
            ExitCode::FAILURE
        }
    }
}

fn read_surface_file(path: &std::path::Path) -> anyhow::Result<TriangleSurface> {
    let (surface, warnings) = read_surface(path, &Default::default())?;
    for w in &warnings {
        eprintln!("warning: {}: {w}", path.display());
    }
    Ok(surface)
}

/// An option outside its range, said in the words the user wrote it in: the flag when a flag
/// set it, else the options file and the field.
fn option_error_text(e: &tubehex::pipeline::OptionError, args: &MeshArgs) -> String {
    let flag = match e.field {
        "resampling.sampling" if args.sampling.is_some() => Some("--sampling"),
        "connection.flat_threshold" if args.flat_threshold.is_some() => Some("--flat-threshold"),
        "connection.cube_angle_deg" if args.cube_angle.is_some() => Some("--cube-angle"),
        "subdivision_levels" if args.subdivide.is_some() => Some("--subdivide"),
        "subdivision_factor" if args.subdivision_factor.is_some() => Some("--subdivision-factor"),
        "local_refinement.max_hex_size" if args.max_hex_size.is_some() => Some("--max-hex-size"),
        "retry_below" if args.retry_below.is_some() => Some("--retry-below"),
        _ => None,
    };
    match (flag, &args.options) {
        (Some(flag), _) => format!("{flag} {}: must be {}", e.value, e.rule),
        (None, Some(path)) => format!("{}: {e}", path.display()),
        (None, None) => e.to_string(),
    }
}

fn run_mesh(args: MeshArgs) -> anyhow::Result<()> {
    let format = match MeshFormat::from_extension(&args.output) {
        Some(MeshFormat::Msh41) if args.msh_version == "2.2" => MeshFormat::Msh22,
        Some(f) => f,
        None => anyhow::bail!(
            "{}: unknown mesh format (use .vtu, .vtk, .msh, .mesh or .inp)",
            args.output.display()
        ),
    };
    let surface_input = SurfaceFormat::from_extension(&args.input).is_some();
    let skeleton = if surface_input {
        None
    } else {
        let (skeleton, warnings) = read_skeleton(
            &args.input,
            &ReadOptions {
                default_radius: args.radius,
            },
        )?;
        for w in &warnings {
            eprintln!("warning: {}: {w}", args.input.display());
        }
        Some(skeleton)
    };
    let surface_path = match (&args.surface, surface_input) {
        (Some(_), true) => anyhow::bail!(
            "{}: --surface goes with a skeleton input, not a surface",
            args.input.display()
        ),
        (Some(path), false) => Some(path.clone()),
        (None, true) => Some(args.input.clone()),
        (None, false) => None,
    };
    let surface = match &surface_path {
        Some(path) => Some(read_surface_file(path)?),
        None => None,
    };
    let mut opts = match &args.options {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("{}: cannot read the options", path.display()))?;
            serde_json::from_str::<MeshOptions>(&text)
                .with_context(|| format!("{}: invalid options", path.display()))?
        }
        None => MeshOptions::DEFAULT,
    };
    opts.resample &= !args.no_resample;
    if let Some(s) = args.sampling {
        opts.resampling.sampling = s;
    }
    if let Some(t) = args.flat_threshold {
        opts.connection.flat_threshold = t;
    }
    if let Some(a) = args.cube_angle {
        opts.connection.cube_angle_deg = a;
    }
    opts.connection.choose_best &= !args.paper_priority;
    if let Some(d) = args.split_degree {
        opts.junctions.min_degree = d;
    }
    if let Some(levels) = args.subdivide {
        opts.subdivision_levels = levels;
    }
    if let Some(parts) = args.subdivision_factor {
        opts.subdivision_factor = parts;
    }
    opts.local_refinement
        .branches
        .extend_from_slice(&args.refine_branch);
    if let Some(size) = args.max_hex_size {
        opts.local_refinement.max_hex_size = size;
    }
    if let Some(below) = args.retry_below {
        opts.retry_below = Some(below);
    }
    if let Some(hexes) = args.finer_level_max_hexes {
        opts.finer_level_max_hexes = hexes;
    }
    opts.pad &= !args.no_pad;
    if args.pad_before_subdivision {
        opts.padding.before_subdivision = Some(true);
    }
    opts.optimize &= !args.no_optimize;
    if args.coarse {
        opts = MeshOptions {
            connection: opts.connection,
            resampling: opts.resampling,
            junctions: opts.junctions,
            resample: opts.resample,
            ..MeshOptions::COARSE
        };
    }
    if let Err(e) = opts.check() {
        anyhow::bail!("{}", option_error_text(&e, &args));
    }
    let bar = std::io::stderr().is_terminal().then(|| {
        let bar = indicatif::ProgressBar::new(1);
        if let Ok(style) = indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} {msg}") {
            bar.set_style(style);
        }
        bar
    });
    let progress = Progress { bar };
    let out: MeshOutput = match (&surface, &skeleton) {
        (Some(surface), skeleton) => mesh_surface(surface, skeleton.as_ref(), &opts, &progress)?,
        (None, Some(skeleton)) => mesh_skeleton(skeleton, &opts, &progress)?,
        (None, None) => anyhow::bail!("{}: nothing to mesh", args.input.display()),
    };
    if let Some(path) = &args.save_skeleton {
        let used: Option<&Skeleton> = out.extracted.as_ref().or(skeleton.as_ref());
        if let Some(sk) = used {
            std::fs::write(path, sk.to_json())
                .with_context(|| format!("{}: cannot write the skeleton", path.display()))?;
        }
    }
    let t = std::time::Instant::now();
    write_mesh_file(&args.output, &out.mesh, &out.scaled_jacobian, format)?;
    let mut report = out.report;
    report.timings_ms.push(tubehex::pipeline::StageTiming {
        stage: "write".into(),
        ms: t.elapsed().as_secs_f64() * 1e3,
    });
    if let Some(bar) = progress.bar {
        bar.finish_and_clear();
    }
    if let Some(path) = &args.report {
        let json = serde_json::to_vec_pretty(&report)?;
        std::fs::write(path, json)
            .with_context(|| format!("{}: cannot write the report", path.display()))?;
    }
    Ok(())
}
