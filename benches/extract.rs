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

fn extract(c: &mut Criterion) {
    let mut group = c.benchmark_group("extract");
    group.sample_size(10);
    for file in SURFACES {
        let Some(surface) = read(file) else { continue };
        group.bench_function(name(file), |b| {
            b.iter(|| extract_skeleton(&surface, &ExtractOptions::DEFAULT))
        });
    }
    group.finish();
}

fn surface_job(c: &mut Criterion) {
    let mut group = c.benchmark_group("surface_job");
    group.sample_size(10);
    for file in SURFACES {
        let Some(surface) = read(file) else { continue };
        group.bench_function(name(file), |b| {
            b.iter(|| mesh_surface(&surface, None, &MeshOptions::DEFAULT, &Silent))
        });
    }
    group.finish();
}

criterion_group!(benches, extract, surface_job);
criterion_main!(benches);
