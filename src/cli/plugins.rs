use clap::Subcommand;
use mpcfolio_core::plugin::Source;
use mpcfolio_core::Result;

#[derive(Subcommand, Debug)]
pub enum PluginsCommand {
    /// Every registered plugin: kind, name, version, size of its configuration space and the
    /// file it came from; then the libraries that failed to load.
    List {
        /// Print JSON lines instead of a table.
        #[arg(long)]
        json: bool,
    },
}

struct Row {
    kind: &'static str,
    name: String,
    version: String,
    space: Option<usize>,
    source: String,
}

pub fn run(cmd: PluginsCommand) -> Result<()> {
    let PluginsCommand::List { json } = cmd;
    let (registry, errors, libraries) = crate::wiring::registry_and_errors()?;
    let rows = rows(&registry);
    for r in &rows {
        if json {
            println!("{}", r.to_json());
        } else {
            let space = r.space.map_or("-".to_string(), |n| n.to_string());
            println!(
                "{:<12} {:<34} {:<8} {:>5}  {}",
                r.kind, r.name, r.version, space, r.source
            );
        }
    }
    if !json {
        for lib in libraries {
            let count = lib.plugins.len();
            eprintln!(
                "loaded {} ({} {}): {count} plugin{}",
                lib.path.display(),
                lib.crate_name,
                lib.version,
                if count == 1 { "" } else { "s" }
            );
        }
    }
    for e in &errors {
        eprintln!("error: {e}");
    }
    Ok(())
}

/// What `plugins list --json` prints, as one JSON array, and the load errors' messages.
pub fn table() -> Result<(serde_json::Value, Vec<String>)> {
    let (registry, errors, _) = crate::wiring::registry_and_errors()?;
    let rows = rows(&registry).iter().map(Row::to_json).collect();
    Ok((rows, errors.iter().map(|e| e.to_string()).collect()))
}

impl Row {
    fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "kind": self.kind, "name": self.name, "version": self.version,
            "space_size": self.space, "source": self.source,
        })
    }
}

fn rows(registry: &mpcfolio_core::plugin::Registry) -> Vec<Row> {
    let source = |s: &Source| s.to_string();
    let mut rows = Vec::new();
    for (c, s) in registry.model_classes() {
        rows.push(Row {
            kind: "model-class",
            name: c.name().into(),
            version: c.version().into(),
            space: Some(c.space().len()),
            source: source(s),
        });
    }
    for (o, s) in registry.optimizers() {
        rows.push(Row {
            kind: "optimizer",
            name: o.name().into(),
            version: o.version().into(),
            space: Some(o.space().len()),
            source: source(s),
        });
    }
    for (c, s) in registry.simulators() {
        rows.push(Row {
            kind: "simulator",
            name: c.name().into(),
            version: c.version().into(),
            space: Some(c.space().len()),
            source: source(s),
        });
    }
    for (b, s) in registry.benchmarks() {
        // Built-in benchmarks are versioned with the host, which is built with them.
        let version = match (b.version(), s) {
            ("", Source::BuiltIn(_)) => env!("CARGO_PKG_VERSION").to_string(),
            (v, _) => v.to_string(),
        };
        rows.push(Row {
            kind: "benchmark",
            name: b.name().into(),
            version,
            space: None,
            source: source(s),
        });
    }
    rows
}
