//! MLP training throughput, side by side with PyTorch on the CPU (bench/peers/torch_mlp.py).
//!
//! Both train AutoMPC's default MLP (2 × 128 relu, float32, batch 64, Adam lr 1e-3, SmoothL1)
//! on the same standardised cart-pole arrays (100 trajectories × 200 steps), one thread, the
//! same number of epochs and seeds, and report samples per second and the training loss.
//!
//! cargo bench -p mpcfolio-sysid --bench mlp_train -- [--epochs 20] [--seeds 0,1,2]
//!     [--hidden 128,128] [--nonlin relu] [--batchnorm] [--lr 1e-3] [--out DIR]
//!     [--torch-python PATH | --no-torch] [--dataloader] [--no-full | --full-epochs N]
//!     [--double]
//!
//! The peer's python defaults to $TORCH_PEER_PYTHON, else the venv that
//! scripts/setup-torch-peer.sh makes. `--dataloader` also runs AutoMPC's DataLoader loop
//! (slow; first seed only). `--no-full` skips timing the full default fit (200 epochs, or
//! `--full-epochs N`) and the inference timings that use its model. `--double` trains both
//! in float64.

use mpcfolio_core::data::Dataset;
use mpcfolio_core::plugin::{Benchmark, ModelClass};
use mpcfolio_core::rng;
use mpcfolio_sysid::mlp::{training_data, MlpClass, BATCH_SIZE};
use mpcfolio_sysid::nn::{self, huber_loss, Activation, Architecture, Network};
use serde_json::{json, Value};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

fn arg<'a>(args: &'a [String], name: &str) -> Option<&'a str> {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .map(String::as_str)
}

fn flag(args: &[String], name: &str) -> bool {
    args.iter().any(|a| a == name)
}

fn cartpole(trajectories: usize, steps: usize, seed: u64) -> Dataset {
    use mpcfolio_benchmarks::generate::{generate, GenerateSpec};
    let bench = mpcfolio_benchmarks::analytic::all()
        .into_iter()
        .find(|b| b.name() == "cartpole-swingup")
        .expect("cart-pole is built in");
    let spec = GenerateSpec {
        trajectories,
        steps,
        seed,
        input: Default::default(),
        on_unstable: Default::default(),
    };
    generate(&bench, &spec, &|| {})
        .expect("generation works")
        .dataset
}

/// A 2-d float64 array in NumPy's .npy format (version 1.0).
fn write_npy(path: &Path, data: &[f64], rows: usize, cols: usize) {
    let mut header =
        format!("{{'descr': '<f8', 'fortran_order': False, 'shape': ({rows}, {cols}), }}");
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut bytes = Vec::with_capacity(10 + header.len() + data.len() * 8);
    bytes.extend_from_slice(b"\x93NUMPY\x01\x00");
    bytes.extend_from_slice(&(header.len() as u16).to_le_bytes());
    bytes.extend_from_slice(header.as_bytes());
    for v in data {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    std::fs::write(path, bytes).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let epochs: usize = arg(&args, "--epochs").unwrap_or("20").parse().unwrap();
    let seeds: Vec<u64> = arg(&args, "--seeds")
        .unwrap_or("0,1,2")
        .split(',')
        .map(|s| s.parse().unwrap())
        .collect();
    let hidden_arg = arg(&args, "--hidden").unwrap_or("128,128");
    let hidden: Vec<usize> = hidden_arg.split(',').map(|s| s.parse().unwrap()).collect();
    let nonlin = arg(&args, "--nonlin").unwrap_or("relu");
    let activation = Activation::parse(nonlin).expect("relu, tanh, sigmoid or selu");
    let batchnorm = flag(&args, "--batchnorm");
    // The MLP class trains in f32; `--double` times the f64 trainer instead.
    let precision = if flag(&args, "--double") {
        nn::Precision::Double
    } else {
        nn::Precision::Single
    };
    let dtype = match precision {
        nn::Precision::Single => "float32",
        nn::Precision::Double => "float64",
    };
    let lr: f64 = arg(&args, "--lr").unwrap_or("1e-3").parse().unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let out = arg(&args, "--out")
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join("target/mlp_train"));
    std::fs::create_dir_all(&out).unwrap();
    let out = std::fs::canonicalize(&out).unwrap();

    // ---- data: what the MLP class trains on ----
    let t = Instant::now();
    let data = cartpole(100, 200, 0);
    let train = training_data(&data, 1).unwrap();
    let (rows, inputs, outputs) = (train.rows, train.input.mean.len(), train.output.mean.len());
    write_npy(&out.join("x.npy"), &train.x, rows, inputs);
    write_npy(&out.join("y.npy"), &train.y, rows, outputs);
    println!(
        "data: cart-pole 100 × 200, {rows} transitions, {inputs} inputs → {outputs} outputs \
         ({:.2} s to generate and export to {})",
        t.elapsed().as_secs_f64(),
        out.display()
    );

    // ---- ours ----
    let arch = Architecture {
        inputs,
        hidden: hidden.clone(),
        outputs,
        activation,
        batchnorm,
    };
    let settings = nn::TrainSettings {
        epochs,
        batch_size: BATCH_SIZE,
        lr,
        precision,
    };
    let mut results: Vec<Value> = Vec::new();
    for &seed in &seeds {
        let mut rng = rng::seeded(seed);
        let mut net = Network::new(&arch, &mut rng);
        let t = Instant::now();
        let report = nn::train(&mut net, &train.x, &train.y, &settings, &mut rng);
        let train_s = t.elapsed().as_secs_f64();
        let mut prediction = vec![0.0; rows * outputs];
        net.predict(&train.x, rows, &mut prediction);
        let final_loss = huber_loss(&prediction, &train.y);
        results.push(json!({
            "impl": "mpcfolio", "seed": seed, "epochs": epochs, "rows": rows,
            "hidden": hidden, "nonlin": nonlin, "batchnorm": batchnorm, "lr": lr,
            "batch": BATCH_SIZE, "dtype": dtype, "train_s": train_s,
            "samples_per_s": (epochs * rows) as f64 / train_s,
            "epoch_loss": report.epoch_loss, "final_loss": final_loss,
        }));
    }

    // ---- PyTorch ----
    let python = if flag(&args, "--no-torch") {
        None
    } else {
        arg(&args, "--torch-python")
            .map(PathBuf::from)
            .or_else(|| std::env::var_os("TORCH_PEER_PYTHON").map(PathBuf::from))
            .or_else(|| Some(PathBuf::from("/opt/mpcfolio-peers/torch-venv/bin/python")))
            .filter(|p| p.exists())
    };
    let seeds_arg = seeds
        .iter()
        .map(u64::to_string)
        .collect::<Vec<_>>()
        .join(",");
    let run_torch = |mode: &str, seeds: &str| -> Vec<Value> {
        let Some(python) = &python else {
            return Vec::new();
        };
        let mut cmd = Command::new(python);
        cmd.arg(root.join("bench/peers/torch_mlp.py"))
            .args(["--data", &out.display().to_string()])
            .args(["--epochs", &epochs.to_string(), "--seeds", seeds])
            .args(["--hidden", hidden_arg, "--nonlin", nonlin, "--mode", mode])
            .args(["--lr", &lr.to_string(), "--dtype", dtype])
            .env("OMP_NUM_THREADS", "1")
            .env("MKL_NUM_THREADS", "1");
        if batchnorm {
            cmd.arg("--batchnorm");
        }
        let output = cmd.output().expect("the torch peer runs");
        if !output.status.success() {
            eprintln!(
                "torch peer failed:\n{}",
                String::from_utf8_lossy(&output.stderr)
            );
            return Vec::new();
        }
        String::from_utf8_lossy(&output.stdout)
            .lines()
            .map(|l| serde_json::from_str(l).expect("the torch peer prints JSON lines"))
            .collect()
    };
    let torch = run_torch("tensor", &seeds_arg);
    let dataloader = if flag(&args, "--dataloader") {
        run_torch(
            "dataloader",
            &seeds_arg[..seeds_arg.find(',').unwrap_or(seeds_arg.len())],
        )
    } else {
        Vec::new()
    };
    if python.is_none() {
        println!("torch peer: not found (run scripts/setup-torch-peer.sh or pass --torch-python)");
    }

    // ---- summary ----
    let field =
        |rs: &[Value], f: &str| -> Vec<f64> { rs.iter().filter_map(|r| r[f].as_f64()).collect() };
    let last_epoch = |rs: &[Value]| -> Vec<f64> {
        rs.iter()
            .filter_map(|r| r["epoch_loss"].as_array()?.last()?.as_f64())
            .collect()
    };
    println!(
        "\nMLP {hidden:?} {nonlin}{}, batch {BATCH_SIZE}, Adam lr {lr}, SmoothL1, {dtype}, one \
         thread, {epochs} epochs, seeds {seeds:?}",
        if batchnorm { " + batchnorm" } else { "" }
    );
    println!(
        "{:<22} {:>14} {:>10} {:>22} {:>16}",
        "implementation", "samples/s", "s/epoch", "last-epoch loss", "final loss"
    );
    let ours_rate = mean(&field(&results, "samples_per_s"));
    for (name, rs) in [
        ("mpcfolio", &results),
        ("torch (tensor loop)", &torch),
        ("torch (DataLoader)", &dataloader),
    ] {
        if rs.is_empty() {
            continue;
        }
        let rate = mean(&field(rs, "samples_per_s"));
        let per_epoch = mean(&field(rs, "train_s")) / epochs as f64;
        let last = last_epoch(rs);
        let spread = last.iter().cloned().fold(f64::NAN, f64::max)
            - last.iter().cloned().fold(f64::NAN, f64::min);
        println!(
            "{name:<22} {rate:>14.0} {per_epoch:>10.4} {:>14.6} ± {:<6.1e} {:>16.6}",
            mean(&last),
            spread / 2.0,
            mean(&field(rs, "final_loss")),
        );
    }
    let mut summary = json!({
        "epochs": epochs, "rows": rows, "seeds": seeds, "hidden": hidden, "nonlin": nonlin,
        "batchnorm": batchnorm, "lr": lr, "ours": results, "torch": torch,
        "torch_dataloader": dataloader,
    });
    if !torch.is_empty() {
        let ratio = ours_rate / mean(&field(&torch, "samples_per_s"));
        let ours_loss = mean(&last_epoch(&results));
        let torch_loss = mean(&last_epoch(&torch));
        let diff = (ours_loss - torch_loss) / torch_loss;
        println!(
            "throughput ratio mpcfolio / torch: {ratio:.2}×; last-epoch loss differs by {:+.2} %",
            100.0 * diff
        );
        summary["ratio"] = json!(ratio);
        summary["loss_rel_diff"] = json!(diff);
        if !dataloader.is_empty() {
            let r = ours_rate / mean(&field(&dataloader, "samples_per_s"));
            println!("throughput ratio mpcfolio / torch DataLoader (AutoMPC's loop): {r:.1}×");
            summary["ratio_dataloader"] = json!(r);
        }
    }

    // ---- the full default fit, as the tuner runs it ----
    if !flag(&args, "--no-full") {
        let full_epochs = arg(&args, "--full-epochs").map_or(200, |e| e.parse().unwrap());
        let class = MlpClass::mlp().with_epochs(full_epochs);
        let config = class.space().default_configuration();
        let t = Instant::now();
        let model = class
            .fit_checked(&data, &config, 0)
            .expect("the default MLP fits");
        let full = t.elapsed().as_secs_f64();
        println!(
            "full default fit (MlpClass::fit, {} epochs, data preparation included): {full:.2} s",
            class.epochs()
        );
        summary["full_fit_s"] = json!(full);
        // What a controller pays per model call.
        let traj = &data.trajectories()[0];
        let (n, m) = (data.system().n(), data.system().m());
        let (x, u) = (traj.state(10).to_vec(), traj.control(10).to_vec());
        let (mut next, mut a, mut b) = (vec![0.0; n], vec![0.0; n * n], vec![0.0; n * m]);
        // Best of five runs, since the machine is shared.
        let best = |f: &mut dyn FnMut()| -> f64 {
            (0..5)
                .map(|_| {
                    let t = Instant::now();
                    f();
                    t.elapsed().as_secs_f64()
                })
                .fold(f64::INFINITY, f64::min)
        };
        let calls = 10_000;
        let predict_us = best(&mut || {
            for _ in 0..calls {
                model.predict_batch(&x, &u, &mut next);
            }
        }) / calls as f64
            * 1e6;
        let jacobian_us = best(&mut || {
            for _ in 0..calls {
                model.jacobians(&x, &u, &mut next, &mut a, &mut b);
            }
        }) / calls as f64
            * 1e6;
        let rows_batch = 1000;
        let xs: Vec<f64> = (0..rows_batch).flat_map(|_| x.iter().copied()).collect();
        let us: Vec<f64> = (0..rows_batch).flat_map(|_| u.iter().copied()).collect();
        let mut outs = vec![0.0; rows_batch * n];
        let batch_us = best(&mut || {
            for _ in 0..20 {
                model.predict_batch(&xs, &us, &mut outs);
            }
        }) / (20 * rows_batch) as f64
            * 1e6;
        println!(
            "inference: predict 1 row {predict_us:.2} µs, jacobians {jacobian_us:.2} µs, \
             predict in batches of {rows_batch} {batch_us:.3} µs/row"
        );
        summary["predict_us"] = json!(predict_us);
        summary["jacobians_us"] = json!(jacobian_us);
        summary["predict_batch_us_per_row"] = json!(batch_us);
    }
    let path = out.join("summary.json");
    let mut file = std::fs::File::create(&path).unwrap();
    writeln!(file, "{}", serde_json::to_string_pretty(&summary).unwrap()).unwrap();
    println!("results: {}", path.display());
}
