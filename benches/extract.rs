//! The surface jobs on each shared surface (skipped when the shared data is absent):
//!
//! - `extract/<name>`: skeleton extraction alone;
//! - `surface_job/<name>`: the whole default pipeline of a surface job
//!   (`pipeline::mesh_surface`: extraction, meshing, fit to the surface, distances).

use criterion::{Criterion, criterion_group, criterion_main};
use tubehex::extract::{ExtractOptions, extract_skeleton};
use tubehex::pipeline::{MeshOptions, Silent, mesh_surface};
use tubehex::surface::{TriangleSurface, read_surface};

// The allocator the `tubehex` binary (CLI and service) runs with.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

const SURFACES: [&str; 5] = [
    "cactus.obj",
    "horse.off",
    "fertility.off",
    "santa.off",
    "vessel.off",
];

fn read(file: &str) -> Option<TriangleSurface> {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/surfaces");
    let path = std::path::Path::new(dir).join(file);
    match read_surface(&path, &Default::default()) {
        Ok((surface, _)) => Some(surface),
        Err(e) => {
            eprintln!("skipping {file}: {e}");
            None
        }
    }
}

fn name(file: &str) -> &str {
    file.split('.').next().unwrap_or(file)
}

/// The shared surfaces that could be read, each read once for both groups, with their names.
fn surfaces() -> Vec<(&'static str, TriangleSurface)> {
    SURFACES
        .iter()
        .filter_map(|&file| read(file).map(|s| (name(file), s)))
        .collect()
}

/// One criterion group timing `run` on every surface.
fn bench_each(
    c: &mut Criterion,
    group: &str,
    inputs: &[(&str, TriangleSurface)],
    run: impl Fn(&TriangleSurface),
) {
    let mut group = c.benchmark_group(group);
    group.sample_size(10);
    for (name, surface) in inputs {
        group.bench_function(*name, |b| b.iter(|| run(surface)));
    }
    group.finish();
}

fn benches(c: &mut Criterion) {
    let inputs = surfaces();
    bench_each(c, "extract", &inputs, |s| {
        std::hint::black_box(extract_skeleton(s, &ExtractOptions::DEFAULT)).ok();
    });
    bench_each(c, "surface_job", &inputs, |s| {
        std::hint::black_box(mesh_surface(s, None, &MeshOptions::DEFAULT, &Silent)).ok();
    });
}

/// Criterion, with the allocator tuned as the binary tunes it.
fn configured() -> Criterion {
    tubehex::allocator::reuse_freed_pages();
    Criterion::default()
}

criterion_group! {
    name = all;
    config = configured();
    targets = benches
}
criterion_main!(all);
