//! `capgrasp sample --object FILE --axis X,Y,Z --alpha DEG`: grasps whose approach
//! lies in a cone, from any registered method (CAPGrasp by default, scored by the
//! discriminator and optionally refined). The same `capgrasp_methods::Registry` serves
//! the `sample` job kind.

use std::path::PathBuf;

use capgrasp_methods::{MethodError, ObjectInput, Registry, SampleRequest};
use capgrasp_models::task::Silent;
use capgrasp_models::weights::default_weights_dir;
use capgrasp_models::{Cone, ModelError, RefineMode};
use capgrasp_scan::{ReadOptions, read_path};
use nalgebra::Vector3;

use super::{CliError, Report};

/// Points taken from the object (meshes are surface-sampled) before the sampler's FPS.
const CLOUD_POINTS: usize = 2048;

/// `capgrasp` picks the CAPGrasp variant from `--refine`; other names are used as they
/// are and take no refinement flag.
fn method_name(method: &str, refine: RefineMode) -> Result<String, CliError> {
    if method == "capgrasp" {
        return Ok(capgrasp_methods::capgrasp::variant_name(refine).to_string());
    }
    if refine != RefineMode::None {
        return Err(CliError::bad_input(format!(
            "--refine applies to `--method capgrasp` only; {method} has its own (use e.g. capgrasp-cr)"
        )));
    }
    Ok(method.to_string())
}

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The object: a scan or mesh (PLY, PCD, OBJ, STL, XYZ, CSV).
    #[arg(long)]
    pub object: PathBuf,
    /// Metres per file unit.
    #[arg(long, default_value_t = 1.0)]
    pub scale: f64,
    /// Cone axis: the approach direction (gripper +z) in the object file's frame.
    #[arg(long, value_parser = parse_axis, allow_hyphen_values = true)]
    pub axis: Vector3<f64>,
    /// Cone half-angle in degrees, (0, 180].
    #[arg(long)]
    pub alpha: f64,
    /// Number of grasps.
    #[arg(short = 'n', long = "num", default_value_t = 200)]
    pub n: usize,
    /// Refinement with the discriminator.
    #[arg(long, default_value = "none", value_parser = ["none", "unconstrained", "constrained", "gradient"])]
    pub refine: String,
    /// Sampling method: `capgrasp` (the variant follows --refine), or a registered
    /// name such as `capgrasp-cr` or `antipodal`.
    #[arg(long, default_value = "capgrasp")]
    pub method: String,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Also write the JSON result to this file.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Weights directory (default: $CAPGRASP_WEIGHTS, else the shipped weights).
    #[arg(long)]
    pub weights: Option<PathBuf>,
}

fn parse_axis(s: &str) -> Result<Vector3<f64>, String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|c| {
            c.trim()
                .parse::<f64>()
                .map_err(|_| format!("{c:?} is not a number"))
        })
        .collect::<Result<_, _>>()?;
    match v.as_slice() {
        [x, y, z] => Ok(Vector3::new(*x, *y, *z)),
        _ => Err(format!(
            "expected X,Y,Z (three numbers), got {} values",
            v.len()
        )),
    }
}

pub fn run(args: Args) -> Result<Report, CliError> {
    let cone = Cone::from_degrees(args.axis, args.alpha).map_err(CliError::bad_input)?;
    let refine: RefineMode = args.refine.parse().map_err(CliError::bad_input)?;
    if !(args.scale.is_finite() && args.scale > 0.0) {
        return Err(CliError::bad_input(format!(
            "--scale must be positive, got {}",
            args.scale
        )));
    }
    let scan = read_path(&args.object, &ReadOptions::with_scale(args.scale)).map_err(|e| {
        CliError::bad_input(format!("cannot read object {}: {e}", args.object.display()))
    })?;
    let method = method_name(&args.method, refine)?;
    let weights = args.weights.clone().unwrap_or_else(default_weights_dir);
    let registry = Registry::standard(Some(&weights));
    let sampler = registry.get(&method).map_err(|e| {
        let msg = match &e {
            MethodError::Unavailable { .. } => {
                format!("{e} (train weights with `capgrasp train`, or pass --weights DIR)")
            }
            _ => e.to_string(),
        };
        if args.weights.is_some() || !matches!(e, MethodError::Unavailable { .. }) {
            CliError::BadInput(msg)
        } else {
            CliError::Failed(anyhow::anyhow!(msg))
        }
    })?;
    let input = ObjectInput::from_scan(&scan, CLOUD_POINTS, args.seed);
    let request = SampleRequest {
        cone,
        n: args.n,
        seed: args.seed,
    };
    let out = sampler
        .sample(&input, &request, &Silent)
        .map_err(|e| match e {
            MethodError::BadInput(_)
            | MethodError::Model(ModelError::BadInput(_) | ModelError::Geometry(_)) => {
                CliError::bad_input(e)
            }
            other => CliError::Failed(other.into()),
        })?;
    let json = serde_json::json!({
        "object": args.object.display().to_string(),
        "method": method,
        "cone": {"axis": [cone.axis().x, cone.axis().y, cone.axis().z], "half_angle_deg": cone.half_angle_deg()},
        "refine": refine,
        "seed": args.seed,
        "weights": weights.display().to_string(),
        "grasps": out.grasps,
        "kept_ratio": out.kept_ratio,
        "elapsed_ms": out.elapsed_ms,
    });
    if let Some(path) = &args.out {
        let text = serde_json::to_string_pretty(&json).map_err(|e| CliError::Failed(e.into()))?;
        std::fs::write(path, text)
            .map_err(|e| CliError::bad_input(format!("cannot write {}: {e}", path.display())))?;
    }
    let mut human = format!(
        "{} grasps on {} in a {:.0} deg cone about ({:.3}, {:.3}, {:.3}), refine {}: {:.1}% in the cone, {:.0} ms\n",
        out.grasps.len(),
        args.object.display(),
        cone.half_angle_deg(),
        cone.axis().x,
        cone.axis().y,
        cone.axis().z,
        args.refine,
        100.0 * out.kept_ratio,
        out.elapsed_ms
    );
    human.push_str("rank  score  cone_deg  in_cone  p [m]                      q [w x y z]\n");
    for (i, g) in out.grasps.iter().take(10).enumerate() {
        let p = g.grasp.position;
        let q = g.grasp.wxyz();
        human.push_str(&format!(
            "{:>4}  {:.3}  {:>8.1}  {:>7}  [{:+.3} {:+.3} {:+.3}]  [{:+.3} {:+.3} {:+.3} {:+.3}]\n",
            i + 1,
            g.score,
            g.cone_angle_deg,
            g.in_cone,
            p.x,
            p.y,
            p.z,
            q[0],
            q[1],
            q[2],
            q[3]
        ));
    }
    if let Some(path) = &args.out {
        human.push_str(&format!("all grasps written to {}\n", path.display()));
    }
    Ok(Report { human, json })
}
