//! CBOR encode and decode of the two hottest messages: `state` (every robot, every tick, to each
//! neighbour) and `detections` (every frame; thousands of boxes under an overload attack), plus
//! the lenient path taken by bytes from an encoder that shrinks floats (ciborium).
//! `cargo bench -p advswarm-protocol --bench codec`; figures in BENCHMARKS.md.

use advswarm_protocol::{
    Covariance6, Detection, Detections, Header, RobotId, State, SwarmName, decode, encode_into,
};
use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;

fn header() -> Header {
    let (Ok(swarm), Ok(robot)) = (SwarmName::new("lab"), RobotId::new("tello2")) else {
        panic!("valid names");
    };
    Header::new(swarm, robot, 421, 14_735_000_000)
}

fn state() -> State {
    State {
        header: header(),
        position: [-2.2031, 0.1187, 0.7512],
        velocity: [0.0123, 0.9871, -0.0042],
        covariance: Covariance6::diagonal([0.0391, 0.0391, 0.0391, 0.0213, 0.0213, 0.0213]),
        position_measured: true,
        obs_ratio: 0.8123,
        localized: Some(true),
        accuses: Vec::new(),
    }
}

fn detections(m: usize) -> Detections {
    let boxes = (0..m)
        .map(|i| {
            let f = i as f64;
            Detection {
                class: 81,
                conf: 0.87,
                xywh: [311.2 + f * 0.37, 262.9, 124.5, 75.1 - f * 0.01],
            }
        })
        .collect();
    Detections { header: header(), image_width: 640, image_height: 480, boxes }
}

fn codec(c: &mut Criterion) {
    let mut group = c.benchmark_group("state");
    let msg = state();
    let mut buf = Vec::new();
    encode_into(&msg, &mut buf);
    group.throughput(Throughput::Bytes(buf.len() as u64));
    group.bench_function("encode", |b| b.iter(|| encode_into(black_box(&msg), &mut buf)));
    let bytes = buf.clone();
    group.bench_function("decode", |b| b.iter(|| decode::<State>(black_box(&bytes))));
    let mut foreign = Vec::new();
    if let Err(e) = ciborium::into_writer(&msg, &mut foreign) {
        panic!("ciborium encodes a State: {e}");
    }
    assert_eq!(decode::<State>(&foreign).ok(), Some(msg.clone()), "lenient decode is exact");
    group.bench_function("decode_ciborium_bytes", |b| {
        b.iter(|| decode::<State>(black_box(&foreign)))
    });
    group.finish();

    let mut group = c.benchmark_group("detections");
    for m in [1usize, 10, 1000] {
        let msg = detections(m);
        encode_into(&msg, &mut buf);
        let bytes = buf.clone();
        group.throughput(Throughput::Elements(m as u64));
        group.bench_with_input(BenchmarkId::new("encode", m), &msg, |b, msg| {
            b.iter(|| encode_into(black_box(msg), &mut buf))
        });
        group.bench_with_input(BenchmarkId::new("decode", m), &bytes, |b, bytes| {
            b.iter(|| decode::<Detections>(black_box(bytes)))
        });
    }
    group.finish();
}

criterion_group!(benches, codec);
criterion_main!(benches);
