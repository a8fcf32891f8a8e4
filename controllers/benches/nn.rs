//! One step of seed 000's NN-predictive controller (one corner: NARX 9 hidden, 7 + 7 delays;
//! N2 90, Nu 20, 10 iterations) with the committed weights. Goal: ≤ 1 ms median.

use std::hint::black_box;

use controllers::Controller;
use controllers::nn::{Narx, NnWeightsFile, Nnpc, NnpcConfig, NnpcInput};
use criterion::{Criterion, criterion_group, criterion_main};

fn repo(path: &str) -> String {
    format!("{}/../{path}", env!("CARGO_MANIFEST_DIR"))
}

fn nnpc(c: &mut Criterion) {
    let text = std::fs::read_to_string(repo("configs/nn/seed000_air_narx.json")).unwrap();
    let weights: NnWeightsFile = serde_json::from_str(&text).unwrap();
    #[derive(serde::Deserialize)]
    struct File {
        nnpc: NnpcConfig,
    }
    let ctl = std::fs::read_to_string(repo("configs/controllers/nnpc_seed000.toml")).unwrap();
    let file: File = toml::from_str(&ctl).unwrap();
    let net = Narx::new(&weights.corners[0].network).unwrap();
    let law = Nnpc::new(file.nnpc, net).unwrap();
    let mut state = law.new_state();
    let mut k = 0u32;
    c.bench_function("nnpc_step_one_corner", |b| {
        b.iter(|| {
            k = k.wrapping_add(1);
            // A deflection moving like the bump response, a small desired track.
            let d = 0.02 * (f64::from(k % 700) * 0.06).sin();
            let input = NnpcInput {
                measurement: black_box(d),
                reference: 0.2 * d,
            };
            black_box(law.step(&mut state, &input, black_box(0.01)))
        });
    });
}

criterion_group!(benches, nnpc);
criterion_main!(benches);
