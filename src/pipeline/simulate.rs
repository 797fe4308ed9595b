//! `mmae simulate`: a seeded record of the paper's gyro model, or of a composite model (`--noise-model`).
use crate::io::out::{check_new_file, write_recording};
use crate::options::{Profile, SimulateOptions};
use crate::pipeline::composite::composite_theta;
use crate::pipeline::error::usage;
use crate::pipeline::input::positive;
use crate::pipeline::report;
use crate::Result;
use mmae_core::model::{RateProfile, Recording, Scenario};

fn three(s: &str, what: &str) -> Result<[f64; 3]> {
    let v: std::result::Result<Vec<f64>, _> = s.split(',').map(|x| x.trim().parse::<f64>()).collect();
    match v.map_err(|_| usage(what, format!("'{s}' is not a number list")))?.as_slice() {
        [x] => Ok([*x; 3]),
        [x, y, z] => Ok([*x, *y, *z]),
        _ => Err(usage(what, format!("'{s}': give one value or three comma-separated")).into()),
    }
}

pub fn simulate(a: SimulateOptions) -> Result<()> {
    check_new_file(&a.out, a.force)?;
    if let Some(name) = &a.noise_model {
        return simulate_composite(&a, name);
    }
    if a.theta.is_some() {
        return Err(usage("--theta", "is the parameter list of --noise-model; give the model too").into());
    }
    let profile = match a.profile.unwrap_or(Profile::Slew) {
        Profile::Static => RateProfile::Static,
        Profile::Constant => RateProfile::Constant { rate: three(a.rate.as_deref().unwrap_or("0,0,0.1"), "--rate")? },
        Profile::Slew => RateProfile::default_slew(),
        Profile::HandHeld => RateProfile::hand_held(),
    };
    if a.rate.is_some() && a.profile != Some(Profile::Constant) {
        return Err(usage("--rate", "is the rate of --profile constant; give that profile too").into());
    }
    let gyro_offset = a.gyro_offset.unwrap_or(0.0);
    if !(gyro_offset.is_finite() && gyro_offset.abs() <= 1.0) {
        return Err(usage("--gyro-offset", format!("{gyro_offset} must be a number of seconds within +-1")).into());
    }
    let s = Scenario {
        dt: a.dt,
        duration_s: a.duration,
        q: three(a.q.as_deref().unwrap_or("1e-8"), "--q")?,
        r: three(a.r.as_deref().unwrap_or("1e-4"), "--r")?,
        profile,
        gyro_offset_s: gyro_offset,
        scale_factor: three(a.scale_factor.as_deref().unwrap_or("0"), "--scale-factor")?,
        misalignment: three(a.misalignment.as_deref().unwrap_or("0"), "--misalignment")?,
        nonorthogonality: three(a.nonorthogonality.as_deref().unwrap_or("0"), "--nonorthogonality")?,
        ..Scenario::demo(a.seed)
    };
    s.validate()?;
    let mut rec = mmae_core::model::simulate(&s);
    if a.gyro_only {
        (rec.truth_q, rec.truth_rate, rec.truth_bias) = (None, None, None);
    }
    write_recording(&a.out, &rec, !a.quiet)?;
    report::print_table(
        "mmae simulate",
        &[
            ("file".into(), a.out.display().to_string()),
            ("samples".into(), rec.len().to_string()),
            ("Q per axis".into(), format!("{:?}", s.q)),
            ("R per axis".into(), format!("{:?}", s.r)),
        ],
    );
    Ok(())
}

/// `simulate --noise-model`: a static gyro record under a composite model, one independent stream per axis.
fn simulate_composite(a: &SimulateOptions, name: &str) -> Result<()> {
    use mmae_core::model::composite::{simulate_axis, Model};
    // the options of the paper's simulation do nothing here: refused, not ignored (--gyro-only says what
    // this record is anyway)
    let given = [
        ("--q", a.q.is_some()),
        ("--r", a.r.is_some()),
        ("--profile", a.profile.is_some()),
        ("--rate", a.rate.is_some()),
        ("--gyro-offset", a.gyro_offset.is_some()),
        ("--scale-factor", a.scale_factor.is_some()),
        ("--misalignment", a.misalignment.is_some()),
        ("--nonorthogonality", a.nonorthogonality.is_some()),
    ];
    if let Some((opt, _)) = given.iter().find(|(_, g)| *g) {
        return Err(usage(opt, "does not apply to --noise-model (a static record of the composite model's noise, set by --theta)").into());
    }
    let model = Model::parse(name).map_err(|m| usage("--noise-model", m))?;
    let theta = composite_theta(&model, a.theta.as_deref(), a.dt, "--noise-model")?;
    let params = model.params(a.dt);
    positive("--dt", a.dt)?;
    positive("--duration", a.duration)?;
    let n = (a.duration / a.dt).round() as usize;
    let axes: Vec<Vec<f64>> = (0..3).map(|ax| simulate_axis(&model, &theta, a.dt, n, a.seed, 100 + ax as u64)).collect();
    let rec = Recording {
        source: "simulated".into(),
        t: (0..n).map(|k| k as f64 * a.dt).collect(),
        gyro: (0..n).map(|k| [axes[0][k], axes[1][k], axes[2][k]]).collect(),
        ..Default::default()
    };
    write_recording(&a.out, &rec, !a.quiet)?;
    report::print_table(
        "mmae simulate",
        &[
            ("file".into(), a.out.display().to_string()),
            ("samples".into(), rec.len().to_string()),
            ("noise model".into(), model.name()),
            (
                "parameters".into(),
                params.iter().zip(&theta).map(|(p, v)| format!("{} {v:e} {}", p.name, p.unit)).collect::<Vec<_>>().join(", "),
            ),
        ],
    );
    Ok(())
}
