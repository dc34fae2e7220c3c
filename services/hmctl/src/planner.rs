//! `hmctl plan make SPEC -o PLAN`: the task planner (crate `hmctr-planner`) on files. The
//! spec names its model file (relative to the spec); the tools and the arm come from the
//! config directory (`planner.toml`, `titan2.toml`). Needs no lab. `hmctl plan new` (the
//! wizard) writes such a spec and plans it the same way.

use std::path::{Path, PathBuf};

use anyhow::anyhow;
use hmctr_planner::{make, parse_spec, Inputs, Made, PlannerConfig, Refusal};

fn read(path: &Path) -> anyhow::Result<String> {
    std::fs::read_to_string(path).map_err(|e| anyhow!("{}: {e}", path.display()))
}

/// What a plan is made with besides the spec and the model.
pub struct Tools {
    pub config: PlannerConfig,
    pub config_path: PathBuf,
    pub titan: hmctr_kinematics::Titan2,
    /// The servo's `[motion] position_margin_deg`, rad.
    pub joint_margin: f64,
}

/// The servo's `[motion] position_margin_deg` from `servo.toml`, rad: a plan whose goal lies
/// closer to a joint limit is one the servo refuses, so the checks here demand it too.
pub fn servo_joint_margin(config_dir: &Path) -> anyhow::Result<f64> {
    let path = config_dir.join("servo.toml");
    let servo: toml::Value =
        toml::from_str(&read(&path)?).map_err(|e| anyhow!("{}: {e}", path.display()))?;
    servo
        .get("motion")
        .and_then(|m| m.get("position_margin_deg"))
        .and_then(toml::Value::as_float)
        .filter(|m| m.is_finite() && *m >= 0.0)
        .map(f64::to_radians)
        .ok_or_else(|| anyhow!("{}: no [motion] position_margin_deg", path.display()))
}

impl Tools {
    pub fn load(config_dir: &Path) -> anyhow::Result<Self> {
        let config_path = config_dir.join("planner.toml");
        let config =
            PlannerConfig::from_toml_str(&read(&config_path)?, &config_path.display().to_string())?;
        let titan_path = config_dir.join("titan2.toml");
        let titan = hmctr_kinematics::Titan2::load(&titan_path)
            .map_err(|e| anyhow!("{}: {e}", titan_path.display()))?;
        Ok(Self {
            config,
            config_path,
            titan,
            joint_margin: servo_joint_margin(config_dir)?,
        })
    }

    /// Plans the spec `text` (named `name`, its model relative to `dir`).
    pub fn plan(
        &self,
        text: &str,
        name: &str,
        dir: &Path,
    ) -> anyhow::Result<Result<Planned, Refusal>> {
        let spec = match parse_spec(text, name) {
            Ok(s) => s,
            Err(problem) => {
                return Ok(Err(Refusal {
                    problem,
                    report: None,
                }))
            }
        };
        let model_path = dir.join(&spec.model.value);
        let model = hmctr_parts::PartList::read(&model_path).map_err(|e| {
            anyhow!(
                "{name}:{}: model: {}: {e}",
                spec.model.line,
                model_path.display()
            )
        })?;
        let inputs = Inputs {
            config: &self.config,
            model: model.parts(),
            titan: &self.titan,
            joint_margin: self.joint_margin,
        };
        Ok(make(&spec, inputs).map(|made| Planned {
            header: format!(
                "# Planned from {name} and the model {} with the tools of {}.\n",
                model_path.display(),
                self.config_path.display()
            ),
            made,
        }))
    }
}

/// A plan made, and the header its file starts with.
pub struct Planned {
    pub made: Made,
    header: String,
}

impl Planned {
    /// The plan file: each line says what its step is for (the parser takes `#` as a
    /// comment).
    pub fn file_text(&self) -> String {
        let made = &self.made;
        // Aligned after the moves; a long `teleop_assist` line takes its comment after it.
        let width = made
            .text
            .lines()
            .filter(|l| l.contains(" move "))
            .map(str::len)
            .max()
            .unwrap_or(0);
        let mut text = self.header.clone();
        for (line, planned) in made.text.lines().zip(&made.steps) {
            text.push_str(&format!("{line:<width$}  # {}\n", planned.what));
        }
        text
    }

    /// Writes the plan file to `out` whole or not at all.
    pub fn write(&self, out: &Path) -> anyhow::Result<()> {
        write_whole(out, &self.file_text())
    }
}

/// `text` into `path` through a temporary file beside it, so no reader sees half of it.
pub fn write_whole(path: &Path, text: &str) -> anyhow::Result<()> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    std::fs::write(&tmp, text).map_err(|e| anyhow!("{}: {e}", tmp.display()))?;
    std::fs::rename(&tmp, path).map_err(|e| anyhow!("{}: {e}", path.display()))
}

/// Plans `spec` into `out`. Prints the check; writes nothing and returns false when the
/// planner refuses.
pub fn make_plan(config_dir: &Path, spec_path: &Path, out: &Path) -> anyhow::Result<bool> {
    let tools = Tools::load(config_dir)?;
    let dir = spec_path.parent().unwrap_or(Path::new("."));
    let name = spec_path.display().to_string();
    match tools.plan(&read(spec_path)?, &name, dir)? {
        Ok(planned) => {
            planned.write(out)?;
            println!("{}", planned.made.report);
            println!(
                "{}: {} steps, {} cuts, written",
                out.display(),
                planned.made.plan.steps.len(),
                planned.made.cuts.len()
            );
            Ok(true)
        }
        Err(refusal) => {
            if let Some(report) = &refusal.report {
                println!("{report}");
            }
            println!("{refusal}");
            println!("{}: not written", out.display());
            Ok(false)
        }
    }
}
