//! Every built-in plugin crate also builds as a cdylib (`plugins/*/dynamic`); loaded through
//! the plugin interface, one plugin of each kind gives results identical to its static
//! registration on the same seed.

mod plugin_support;

use mpcfolio_benchmarks::generate::{generate, GenerateSpec, OnUnstable};
use mpcfolio_benchmarks::inputs::InputKind;
use mpcfolio_core::control::closed_loop::{run, Episode, ModelPlant};
use mpcfolio_core::control::cost::QuadraticCost;
use mpcfolio_core::control::{Ocp, Task, TaskScore};
use mpcfolio_core::data::Dataset;
use mpcfolio_core::plugin::{Benchmark, Model, Registry};
use mpcfolio_core::space::Configuration;
use mpcfolio_plugin_kit::{load_file, Library};
use std::sync::Arc;

fn load(package: &str) -> Library {
    let lib = plugin_support::build(package);
    let (library, errors) = load_file(&lib).unwrap_or_else(|e| panic!("{e}"));
    assert!(errors.is_empty(), "{errors:?}");
    library
}

fn statics() -> Registry {
    let mut r = Registry::new();
    mpcfolio_sim_mujoco::register(&mut r).unwrap();
    mpcfolio_benchmarks::register(&mut r).unwrap();
    mpcfolio_sysid::register(&mut r).unwrap();
    mpcfolio_optimizers::register(&mut r).unwrap();
    r
}

fn spec(trajectories: usize, steps: usize) -> GenerateSpec {
    GenerateSpec {
        trajectories,
        steps,
        seed: 5,
        input: InputKind::Uniform,
        on_unstable: OnUnstable::Fail,
    }
}

fn cartpole_data(registry: &Registry) -> Dataset {
    let bench = registry.benchmark("cartpole-swingup").unwrap();
    generate(bench.as_ref(), &spec(8, 40), &|| {})
        .unwrap()
        .dataset
}

fn predictions(model: &dyn Model, data: &Dataset) -> Vec<f64> {
    let d = model.state_dim();
    let mut out = Vec::new();
    for traj in data.trajectories() {
        for t in 0..traj.len() {
            let mut z = vec![0.0; d];
            model.state_at(traj, t, &mut z);
            let mut next = vec![0.0; d];
            model.predict_batch(&z, traj.control(t), &mut next);
            out.extend(z.into_iter().chain(next));
        }
    }
    out
}

#[test]
fn model_class_dynamic_equals_static() {
    let statics = statics();
    let data = cartpole_data(&statics);
    let library = load("mpcfolio-sysid-dynamic");
    let names: Vec<&str> = library
        .plugins
        .model_classes
        .iter()
        .map(|c| c.name())
        .collect();
    let wanted: Vec<&str> = statics.model_classes().map(|(c, _)| c.name()).collect();
    assert_eq!(names, wanted);
    let dynamic = library
        .plugins
        .model_classes
        .iter()
        .find(|c| c.name() == "ARMLP")
        .unwrap();
    let fixed = statics.model_class("ARMLP").unwrap();
    assert_eq!(dynamic.space().to_json(), fixed.space().to_json());
    assert_eq!(dynamic.capabilities(), fixed.capabilities());
    let config = Configuration::new()
        .with("n_hidden_layers", "1")
        .with("hidden_size_1", 16)
        .with("nonlintype", "tanh")
        .with("lr", 1e-2)
        .with("batchnorm", "false")
        .with("history", 2);
    let config = fixed.space().canonical(&config).unwrap();
    let a = dynamic.fit_checked(&data, &config, 3).unwrap();
    let b = fixed.fit_checked(&data, &config, 3).unwrap();
    assert_eq!(a.parameters(), b.parameters());
    assert_eq!(
        predictions(a.as_ref(), &data),
        predictions(b.as_ref(), &data)
    );
    // A model saved by one loads in the other.
    let c = dynamic
        .load_checked(data.system(), &config, &b.parameters())
        .unwrap();
    assert_eq!(
        predictions(c.as_ref(), &data),
        predictions(b.as_ref(), &data)
    );
}

#[test]
fn optimizer_dynamic_equals_static() {
    let statics = statics();
    let data = cartpole_data(&statics);
    let library = load("mpcfolio-optimizers-dynamic");
    let model: Arc<dyn Model> = Arc::from(
        statics
            .model_class("ARX")
            .unwrap()
            .fit_checked(&data, &Configuration::new().with("history", 2), 0)
            .unwrap(),
    );
    let bench = statics.benchmark("cartpole-swingup").unwrap();
    let sim = bench.simulator().unwrap();
    let (n, m) = (sim.system().n(), sim.system().m());
    let cost = QuadraticCost::diagonal(&vec![1.0; n], &vec![0.01; m], &vec![1.0; n], &vec![0.0; n])
        .unwrap();
    let task = Task {
        initial_state: bench.task().initial_state,
        steps: 15,
        score: TaskScore::StepsOutsideBox {
            lower: vec![f64::NEG_INFINITY; n],
            upper: vec![f64::INFINITY; n],
        },
    };
    for name in ["MPPI", "iLQR"] {
        let dynamic = library
            .plugins
            .optimizers
            .iter()
            .find(|o| o.name() == name)
            .unwrap();
        let fixed = statics.optimizer(name).unwrap();
        assert_eq!(dynamic.needs(), fixed.needs());
        let rollouts: Vec<_> = [dynamic.clone(), fixed]
            .iter()
            .map(|o| {
                let ocp = Ocp::new(
                    Arc::new(cost.clone()),
                    sim.control_bounds().to_vec(),
                    None,
                    sim.system().dt,
                )
                .unwrap();
                let mut controller = o
                    .build_checked(&o.space().default_configuration(), model.clone(), ocp, 9)
                    .unwrap();
                let mut plant = ModelPlant::new(model.as_ref());
                let episode = Episode {
                    task: &task,
                    model: model.as_ref(),
                    state_bounds: None,
                    reward: None,
                    deadline: None,
                };
                run(&mut plant, controller.as_mut(), episode).unwrap()
            })
            .collect();
        assert_eq!(rollouts[0].termination, rollouts[1].termination, "{name}");
        assert_eq!(rollouts[0].controls, rollouts[1].controls, "{name}");
        assert_eq!(rollouts[0].states, rollouts[1].states, "{name}");
        assert_eq!(rollouts[0].score, rollouts[1].score, "{name}");
    }
}

const PENDULUM: &str = r#"<mujoco model="pendulum">
  <option timestep="0.01"/>
  <worldbody>
    <body name="pole">
      <joint name="hinge" type="hinge" axis="0 1 0" damping="0.05"/>
      <geom type="capsule" fromto="0 0 0 0 0 -0.5" size="0.04" mass="1"/>
    </body>
  </worldbody>
  <actuator><motor name="torque" joint="hinge" ctrllimited="true" ctrlrange="-2 2"/></actuator>
</mujoco>"#;

#[test]
fn mujoco_simulator_dynamic_equals_static() {
    let tmp = tempfile::tempdir().unwrap();
    let xml = tmp.path().join("pendulum.xml");
    std::fs::write(&xml, PENDULUM).unwrap();
    let library = load("mpcfolio-sim-mujoco-dynamic");
    let [dynamic] = &library.plugins.simulators[..] else {
        panic!("one simulator class expected");
    };
    let statics = statics();
    let fixed = statics.simulator("mujoco").unwrap();
    let config = Configuration::new().with("substeps", 2);
    let sims = [
        dynamic.open(&xml, &config).unwrap(),
        fixed.open(&xml, &config).unwrap(),
    ];
    assert_eq!(sims[0].system(), sims[1].system());
    assert_eq!(sims[0].control_bounds(), sims[1].control_bounds());
    let paths: Vec<Vec<f64>> = sims
        .iter()
        .map(|sim| {
            let mut session = sim.session().unwrap();
            let mut x = vec![0.3, 0.0];
            let mut path = Vec::new();
            for t in 0..200 {
                let u = [(t as f64 * 0.1).sin() * 1.5];
                let mut next = vec![0.0; 2];
                session.step(&x, &u, &mut next);
                path.extend_from_slice(&next);
                x = next;
            }
            path
        })
        .collect();
    assert_eq!(paths[0], paths[1]);
    // Misuse crosses as an error naming the file.
    let e = dynamic
        .open(&tmp.path().join("missing.xml"), &config)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("missing.xml"), "{e}");
    assert!(e.contains("libmpcfolio_sim_mujoco_dynamic"), "{e}");
}

fn rewards(bench: &dyn Benchmark, data: &Dataset) -> Vec<f64> {
    let Some(mut reward) = bench.step_reward().unwrap() else {
        return Vec::new();
    };
    let traj = &data.trajectories()[0];
    (0..traj.len() - 1)
        .map(|t| reward.reward(traj.state(t), traj.control(t), traj.state(t + 1)))
        .collect()
}

#[test]
fn benchmark_family_dynamic_equals_static() {
    let library = load("mpcfolio-benchmarks-dynamic");
    let statics = statics();
    let family: Vec<Arc<dyn Benchmark>> = statics
        .benchmarks()
        .map(|(b, _)| b.clone())
        .filter(|b| b.name() == "Hopper" || b.variant_of().is_some_and(|(f, _)| f == "Hopper"))
        .collect();
    assert!(family.len() > 5, "Hopper and its variants");
    for fixed in &family {
        let dynamic = library
            .plugins
            .benchmarks
            .iter()
            .find(|b| b.name() == fixed.name())
            .unwrap_or_else(|| panic!("{} is not in the library", fixed.name()));
        assert_eq!(dynamic.variant_of(), fixed.variant_of());
        assert_eq!(dynamic.task(), fixed.task());
        assert_eq!(dynamic.description(), fixed.description());
        let a = generate(dynamic.as_ref(), &spec(3, 30), &|| {})
            .unwrap()
            .dataset;
        let b = generate(fixed.as_ref(), &spec(3, 30), &|| {})
            .unwrap()
            .dataset;
        assert_eq!(a.trajectories(), b.trajectories(), "{}", fixed.name());
        assert_eq!(rewards(dynamic.as_ref(), &a), rewards(fixed.as_ref(), &b));
        let (d2, f2) = (
            dynamic.with_substeps(2).unwrap(),
            fixed.with_substeps(2).unwrap(),
        );
        assert_eq!(
            d2.simulator().unwrap().system(),
            f2.simulator().unwrap().system()
        );
    }
}
