//! `hmctl plan make SPEC -o PLAN`: the task planner (crate `hmctr-planner`) on files. The
//! spec names its model file (relative to the spec); the tools and the arm come from the
//! config directory (`planner.toml`, `titan2.toml`). Needs no lab.

use std::path::Path;

use anyhow::anyhow;
use hmctr_planner::{make, parse_spec, Inputs, PlannerConfig};

fn read(path: &Path) -> anyhow::Result<String> {
    std::fs::read_to_string(path).map_err(|e| anyhow!("{}: {e}", path.display()))
}

/// Plans `spec` into `out`. Prints the plan's steps with what each is for and the check;
/// writes nothing and returns false when the planner refuses.
pub fn make_plan(config_dir: &Path, spec_path: &Path, out: &Path) -> anyhow::Result<bool> {
    let spec_text = read(spec_path)?;
    let spec_name = spec_path.display().to_string();
    let spec = match parse_spec(&spec_text, &spec_name) {
        Ok(s) => s,
        Err(e) => {
            println!("{e}");
            return Ok(false);
        }
    };
    let model_path = spec_path
        .parent()
        .unwrap_or(Path::new("."))
        .join(&spec.model.value);
    let model = hmctr_parts::PartList::read(&model_path).map_err(|e| {
        anyhow!(
            "{spec_name}:{}: model: {}: {e}",
            spec.model.line,
            model_path.display()
        )
    })?;
    let config_path = config_dir.join("planner.toml");
    let config =
        PlannerConfig::from_toml_str(&read(&config_path)?, &config_path.display().to_string())?;
    let titan_path = config_dir.join("titan2.toml");
    let titan = hmctr_kinematics::Titan2::load(&titan_path)
        .map_err(|e| anyhow!("{}: {e}", titan_path.display()))?;
    let inputs = Inputs {
        config: &config,
        model: model.parts(),
        titan: &titan,
    };
    let made = match make(&spec, inputs) {
        Ok(m) => m,
        Err(refusal) => {
            if let Some(report) = &refusal.report {
                println!("{report}");
            }
            println!("{refusal}");
            println!("{}: not written", out.display());
            return Ok(false);
        }
    };
    // Each line says what the step is for (the parser takes `#` as a comment).
    let mut text = format!(
        "# Planned by `hmctl plan make {spec_name}` from {} with the tools of {}.\n",
        model_path.display(),
        config_path.display()
    );
    // Aligned after the moves; a long `teleop_assist` line just takes its comment after it.
    let width = made
        .text
        .lines()
        .filter(|l| l.contains(" move "))
        .map(str::len)
        .max()
        .unwrap_or(0);
    for (line, planned) in made.text.lines().zip(&made.steps) {
        text.push_str(&format!("{line:<width$}  # {}\n", planned.what));
    }
    let tmp = out.with_extension("plan.tmp");
    std::fs::write(&tmp, &text).map_err(|e| anyhow!("{}: {e}", tmp.display()))?;
    std::fs::rename(&tmp, out).map_err(|e| anyhow!("{}: {e}", out.display()))?;
    println!("{}", made.report);
    println!(
        "{}: {} steps, {} cuts, written",
        out.display(),
        made.plan.steps.len(),
        made.cuts.len()
    );
    Ok(true)
}
