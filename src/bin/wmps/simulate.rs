//! `wmps simulate --postures N --seed S [--no-mechanical] --out DATASET --truth TRUTH`
//! (INTERFACE.md): a dataset of the simulated rig (MODEL.md noise) and its truth. The
//! same seed gives the same files.
use crate::SimulateArgs;
use std::path::Path;
use wmps::sim::{simulate_seeded, RigConfig};

/// Runs the subcommand.
pub fn run(args: &SimulateArgs) -> Result<(), String> {
    if args.postures == 0 || args.postures > 100_000 {
        return Err(format!(
            "--postures {}: must lie in 1..=100000",
            args.postures
        ));
    }
    let config = RigConfig::default()
        .with_postures(args.postures)
        .with_mechanical(!args.no_mechanical);
    let sim = simulate_seeded(&config, args.seed).map_err(|e| format!("simulate: {e}"))?;
    let dataset = dataset_json::write(&sim.dataset)?;
    let truth = serde_json::to_string_pretty(&sim.truth)
        .map_err(|e| format!("truth: cannot serialise: {e}"))?;
    write(&args.out, &dataset)?;
    write(&args.truth, &(truth + "\n"))?;
    Ok(())
}

fn write(path: &Path, text: &str) -> Result<(), String> {
    std::fs::write(path, text).map_err(|e| format!("{}: cannot write: {e}", path.display()))
}

/// The dataset file of INTERFACE.md, written here until `wmps::io::write_dataset`
/// lands.
// SWAP: replace with `wmps::io::write_dataset` once the io module is on main.
mod dataset_json {
    use serde::Serialize;
    use wmps::calibration::CalibrationDataset;

    #[derive(Serialize)]
    struct File<'a> {
        transmitter: Transmitter,
        targets: Vec<Target<'a>>,
        postures: Vec<Posture>,
        #[serde(skip_serializing_if = "Option::is_none")]
        mechanical_adjustment: Option<[f64; 2]>,
        noise: Noise,
    }
    #[derive(Serialize)]
    struct Transmitter {
        planes: Vec<Plane>,
    }
    #[derive(Serialize)]
    struct Plane {
        normal: [f64; 3],
        offset: f64,
        fan: [f64; 3],
    }
    #[derive(Serialize)]
    struct Target<'a> {
        id: &'a str,
        position: [f64; 3],
    }
    #[derive(Serialize)]
    struct Posture {
        observations: Vec<Observation>,
        inclinometer: [f64; 2],
    }
    #[derive(Serialize)]
    struct Observation {
        target: String,
        angles: [Option<f64>; 2],
    }
    #[derive(Serialize)]
    struct Noise {
        scan_angle: f64,
        inclinometer: f64,
        mechanical_adjustment: f64,
        target: f64,
    }

    fn v3(v: &nalgebra::Vector3<f64>) -> [f64; 3] {
        [v.x, v.y, v.z]
    }

    /// The dataset as INTERFACE.md's JSON.
    pub fn write(ds: &CalibrationDataset) -> Result<String, String> {
        let planes = ds
            .transmitter
            .fan_planes()
            .iter()
            .map(|p| Plane {
                normal: v3(p.normal()),
                offset: p.offset(),
                fan: v3(p.fan()),
            })
            .collect();
        let targets = ds
            .targets
            .iter()
            .map(|t| Target {
                id: &t.id,
                position: v3(t.position.coords()),
            })
            .collect();
        let mut postures = Vec::with_capacity(ds.postures.len());
        for (n, p) in ds.postures.iter().enumerate() {
            let mut observations = Vec::with_capacity(p.observations.len());
            for o in &p.observations {
                let id = ds
                    .targets
                    .get(o.target)
                    .ok_or_else(|| format!("posture {n}: target index {} out of range", o.target))?
                    .id
                    .clone();
                observations.push(Observation {
                    target: id,
                    angles: o.angles,
                });
            }
            postures.push(Posture {
                observations,
                inclinometer: [p.inclinometer.alpha, p.inclinometer.beta],
            });
        }
        let file = File {
            transmitter: Transmitter { planes },
            targets,
            postures,
            mechanical_adjustment: ds.mechanical_adjustment.map(|r| [r.alpha, r.beta]),
            noise: Noise {
                scan_angle: ds.noise.scan_angle,
                inclinometer: ds.noise.inclinometer,
                mechanical_adjustment: ds.noise.mechanical_adjustment,
                target: ds.noise.target,
            },
        };
        serde_json::to_string_pretty(&file)
            .map(|s| s + "\n")
            .map_err(|e| format!("dataset: cannot serialise: {e}"))
    }
}
