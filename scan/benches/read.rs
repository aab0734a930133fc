//! Reading speed of large uploads. Target: a 1 M-point binary PLY well under a second.
//! Run: cargo bench -p capgrasp-scan --bench read

use capgrasp_scan::{ReadOptions, Scan, WriteFormat, read_bytes, write_bytes};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use nalgebra::{Point3, Vector3};

fn cloud(n: usize) -> Scan {
    let points = (0..n)
        .map(|i| {
            let t = i as f32 * 0.001;
            Point3::new(t.sin() * 0.1, t.cos() * 0.1, (i % 1000) as f32 * 1e-4)
        })
        .collect();
    let mut scan = Scan::cloud(points, None);
    scan.normals = Some(
        (0..n)
            .map(|i| Vector3::new((i as f32).cos(), (i as f32).sin(), 0.0))
            .collect(),
    );
    scan
}

fn bench_read(c: &mut Criterion) {
    let million = cloud(1_000_000);
    let mut group = c.benchmark_group("read_1M_points");
    group.sample_size(10);
    for format in [
        WriteFormat::PlyBinary,
        WriteFormat::PlyBinaryBigEndian,
        WriteFormat::PcdBinary,
        WriteFormat::PcdBinaryCompressed,
    ] {
        let bytes = write_bytes(&million, format).unwrap();
        group.throughput(Throughput::Bytes(bytes.len() as u64));
        group.bench_function(format!("{format:?}"), |b| {
            b.iter(|| read_bytes(&bytes, None, &ReadOptions::default()).unwrap())
        });
    }
    group.finish();

    let small = cloud(100_000);
    let mut group = c.benchmark_group("read_100k_points_text");
    group.sample_size(10);
    for format in [
        WriteFormat::PlyAscii,
        WriteFormat::PcdAscii,
        WriteFormat::Xyz,
    ] {
        let bytes = write_bytes(&small, format).unwrap();
        group.throughput(Throughput::Bytes(bytes.len() as u64));
        group.bench_function(format!("{format:?}"), |b| {
            b.iter(|| read_bytes(&bytes, None, &ReadOptions::default()).unwrap())
        });
    }
    group.finish();
}

criterion_group!(benches, bench_read);
criterion_main!(benches);
