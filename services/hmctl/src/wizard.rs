//! `hmctl plan new`: the seed's task planner windows (report §2.3, Fig. 4) as a terminal
//! wizard, in the seed's order — New/Open, Select tool, Tool settings, Mode selection, Cut
//! point selection, Via points, More cuts (back to Select tool), Check and download, Save as.
//! Each window has defaults (Enter takes them); Esc goes back one window, Ctrl-C leaves with
//! nothing written. It writes the plan and, beside it, the spec of the answers
//! (`PLAN.toml`), so `hmctl plan make PLAN.toml -o PLAN` makes the same plan again.

use std::path::{Path, PathBuf};

use anyhow::anyhow;
use hmctr_planner::{Draft, DraftCut, ToolKind, DEFAULT_ASSIST};
use inquire::{Confirm, InquireError, MultiSelect, Select, Text};

use crate::planner::{write_whole, Planned, Tools};

/// Via points one window takes (the seed's list had no limit; a screenful is plenty).
const MAX_VIA: usize = 20;

/// The seed's windows.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Window {
    NewOpen,
    Model,
    SelectTool,
    ToolSettings,
    ModeSelection,
    CutPoint,
    ViaPoints,
    MoreCuts,
    Check,
    SaveAs,
}

/// What a window leads to.
enum Next {
    To(Window),
    Back,
    Saved,
}

/// The answers so far: the spec, and the cut being planned.
#[derive(Clone, Default)]
struct Answers {
    /// The spec so far; its `model` is an absolute path once the model window is done.
    draft: Draft,
    cut: DraftCut,
}

impl Answers {
    /// The model file, once chosen.
    fn model(&self) -> Option<PathBuf> {
        (!self.draft.model.is_empty()).then(|| PathBuf::from(&self.draft.model))
    }
}

struct Wizard {
    tools: Tools,
    config_dir: PathBuf,
    planned: Option<Planned>,
}

/// Esc: back one window. Ctrl-C: leave.
fn answer<T>(r: Result<T, InquireError>) -> anyhow::Result<Option<T>> {
    match r {
        Ok(v) => Ok(Some(v)),
        Err(InquireError::OperationCanceled) => Ok(None),
        Err(InquireError::OperationInterrupted) => {
            Err(anyhow!("plan new: interrupted, nothing written"))
        }
        Err(e) => Err(anyhow!("plan new: {e}")),
    }
}

/// Asks with `prompt` until `parse` takes the answer; `None` on Esc.
fn ask<T>(
    prompt: &str,
    default: &str,
    help: &str,
    parse: impl Fn(&str) -> Result<T, String>,
) -> anyhow::Result<Option<T>> {
    loop {
        let Some(text) = answer(
            Text::new(prompt)
                .with_default(default)
                .with_help_message(help)
                .prompt(),
        )?
        else {
            return Ok(None);
        };
        match parse(text.trim()) {
            Ok(v) => return Ok(Some(v)),
            Err(e) => println!("  {e}"),
        }
    }
}

fn pose(text: &str) -> Result<[f64; 6], String> {
    let v: Vec<f64> = text
        .split_whitespace()
        .map(|w| {
            w.parse::<f64>()
                .map_err(|_| format!("{w:?} is not a number"))
        })
        .collect::<Result<_, _>>()?;
    v.try_into().map_err(|v: Vec<f64>| {
        format!(
            "six numbers (x y z mm, roll pitch yaw deg), not {}",
            v.len()
        )
    })
}

fn number(text: &str) -> Result<f64, String> {
    text.parse::<f64>()
        .ok()
        .filter(|v| v.is_finite())
        .ok_or_else(|| format!("{text:?} is not a number"))
}

/// Where a relative path typed in the wizard is: from the working directory.
fn from_here(text: &str) -> PathBuf {
    crate::from_cwd(PathBuf::from(text))
}

impl Wizard {
    fn cutting_tools(&self) -> Vec<&hmctr_planner::Tool> {
        self.tools
            .config
            .tools
            .iter()
            .filter(|t| !matches!(t.kind, ToolKind::Gripper))
            .collect()
    }

    fn window(&mut self, w: Window, a: &mut Answers) -> anyhow::Result<Next> {
        Ok(match w {
            Window::NewOpen => {
                let options = vec!["New plan", "Open a spec (a plan's .toml) to change it"];
                let Some(pick) = answer(
                    Select::new("New/Open:", options)
                        .with_help_message("Enter picks; Esc goes back a window; Ctrl-C leaves")
                        .raw_prompt(),
                )?
                else {
                    return Ok(Next::Back);
                };
                if pick.index == 0 {
                    *a = Answers::default();
                    Next::To(Window::Model)
                } else {
                    let Some((draft, path)) = ask(
                        "Spec to open:",
                        "plan.toml",
                        "a spec `plan new` or you wrote",
                        |t| {
                            let path = from_here(t);
                            let text = std::fs::read_to_string(&path)
                                .map_err(|e| format!("{}: {e}", path.display()))?;
                            let draft = Draft::from_toml(&text, &path.display().to_string())
                                .map_err(|e| e.to_string())?;
                            Ok((draft, path))
                        },
                    )?
                    else {
                        return Ok(Next::Back);
                    };
                    let dir = path.parent().unwrap_or(Path::new("."));
                    let model = dir.join(&draft.model);
                    a.draft = draft;
                    a.draft.model = model.display().to_string();
                    Next::To(Window::Check)
                }
            }
            Window::Model => {
                let default = a
                    .model()
                    .unwrap_or_else(|| self.config_dir.join("models/mockup.model"));
                let Some(path) = ask(
                    "Model file (the master part list):",
                    &default.display().to_string(),
                    "the site's model, as `hmctl head save` or autoscan's accept wrote it",
                    |t| {
                        let p = from_here(t);
                        hmctr_parts::PartList::read(&p)
                            .map(|_| p)
                            .map_err(|e| e.to_string())
                    },
                )?
                else {
                    return Ok(Next::Back);
                };
                a.draft.model = path.display().to_string();
                Next::To(Window::SelectTool)
            }
            Window::SelectTool => {
                let tools = self.cutting_tools();
                let previous = a
                    .draft
                    .cut
                    .last()
                    .and_then(|c| c.tool.clone())
                    .unwrap_or(a.draft.tool.clone());
                let start = tools.iter().position(|t| t.name == previous).unwrap_or(0);
                let names: Vec<String> = tools
                    .iter()
                    .map(|t| match t.kind {
                        ToolKind::Saw(s) => {
                            format!("{} (band saw, {:.0} mm throat)", t.name, s.throat * 1e3)
                        }
                        ToolKind::Drill(d) => {
                            format!("{} (drill, {:.0} mm bit)", t.name, d.bit * 1e3)
                        }
                        ToolKind::Gripper => t.name.clone(),
                    })
                    .collect();
                let Some(pick) = answer(
                    Select::new(
                        &format!("Select tool for cut {}:", a.draft.cut.len() + 1),
                        names,
                    )
                    .with_starting_cursor(start)
                    .raw_prompt(),
                )?
                else {
                    return Ok(Next::Back);
                };
                let name = tools[pick.index].name.clone();
                if a.draft.cut.is_empty() {
                    a.draft.tool = name;
                    a.cut.tool = None;
                } else {
                    a.cut.tool = (name != a.draft.tool).then_some(name);
                }
                Next::To(Window::ToolSettings)
            }
            Window::ToolSettings => {
                let name = a.cut.tool.clone().unwrap_or(a.draft.tool.clone());
                let tool = self
                    .tools
                    .config
                    .tool(&name)
                    .expect("picked from the config");
                let feed = match tool.kind {
                    ToolKind::Saw(s) => s.feed,
                    ToolKind::Drill(d) => d.feed,
                    ToolKind::Gripper => 0.0,
                } * 1e3;
                let Some(v) = ask(
                    &format!("Tool settings: {name}'s feed while cutting (mm/s):"),
                    &format!("{feed}"),
                    "the cut's time is its travel over this",
                    |t| {
                        number(t).and_then(|v| {
                            if v > 0.0 {
                                Ok(v)
                            } else {
                                Err("the feed must be positive".into())
                            }
                        })
                    },
                )?
                else {
                    return Ok(Next::Back);
                };
                a.cut.feed_mm_s = (v != feed).then_some(v);
                Next::To(Window::ModeSelection)
            }
            Window::ModeSelection => {
                let modes = vec![
                    "autonomous (the arm cuts by itself)",
                    "teleoperation with assist (the operator cuts, helped)",
                    "pure teleoperation (the operator cuts)",
                ];
                let Some(pick) = answer(Select::new("Mode selection:", modes).raw_prompt())? else {
                    return Ok(Next::Back);
                };
                a.cut.assist = None;
                a.cut.mode = Some(["autonomous", "assist", "teleop"][pick.index].to_string());
                if pick.index == 1 {
                    let functions = hmctr_plan::AssistFunctions::NAMES.to_vec();
                    let default: Vec<usize> = DEFAULT_ASSIST
                        .split('+')
                        .filter_map(|f| functions.iter().position(|g| g == &f))
                        .collect();
                    let Some(picked) = answer(
                        MultiSelect::new("Assist functions (space toggles):", functions)
                            .with_default(&default)
                            .prompt(),
                    )?
                    else {
                        return Ok(Next::Back);
                    };
                    if picked.is_empty() {
                        println!("  no function picked: {DEFAULT_ASSIST}");
                    } else {
                        a.cut.assist = Some(picked.join("+"));
                    }
                }
                Next::To(Window::CutPoint)
            }
            Window::CutPoint => {
                let model_path = a.model().expect("the model window comes first");
                let model = hmctr_parts::PartList::read(&model_path).map_err(|e| anyhow!("{e}"))?;
                let pipes: Vec<(usize, &hmctr_parts::Part)> = model
                    .parts()
                    .iter()
                    .enumerate()
                    .filter(|(_, p)| p.kind == hmctr_parts::PartKind::Pipe)
                    .collect();
                if pipes.is_empty() {
                    println!("  {} has no pipe to cut", model_path.display());
                    return Ok(Next::Back);
                }
                let names: Vec<String> = pipes
                    .iter()
                    .map(|(i, p)| {
                        let o = p.position * 1e3;
                        let axis = p.orientation * nalgebra::Vector3::z();
                        format!(
                            "part {}: a {} pipe, {:.0} mm from ({:.0}, {:.0}, {:.0}) mm along ({:.2}, {:.2}, {:.2})",
                            i + 1,
                            p.size,
                            p.length.unwrap_or(0.0) * 1e3,
                            o.x,
                            o.y,
                            o.z,
                            axis.x,
                            axis.y,
                            axis.z
                        )
                    })
                    .collect();
                let Some(pick) = answer(
                    Select::new("Cut point selection: the part to cut", names).raw_prompt(),
                )?
                else {
                    return Ok(Next::Back);
                };
                let (index, part) = pipes[pick.index];
                let length = part.length.unwrap_or(0.0) * 1e3;
                let Some(offset) = ask(
                    "Cut plane: distance from the pipe's base end (mm):",
                    &format!("{:.0}", length / 2.0),
                    &format!("inside 0 … {length:.0} mm"),
                    |t| {
                        number(t).and_then(|v| {
                            if v > 0.0 && v < length {
                                Ok(v)
                            } else {
                                Err(format!(
                                    "{v} mm is not inside the pipe (0 … {length:.0} mm)"
                                ))
                            }
                        })
                    },
                )?
                else {
                    return Ok(Next::Back);
                };
                let Some(angle) = ask(
                    "Approach arrow: its turn about the axis (degrees, or auto):",
                    "auto",
                    "0 points across the pipe away from the arm; + turns it down over a level pipe",
                    |t| {
                        if t == "auto" {
                            Ok(None)
                        } else {
                            number(t).map(Some)
                        }
                    },
                )?
                else {
                    return Ok(Next::Back);
                };
                a.cut.part = index as i64 + 1;
                a.cut.offset_mm = offset;
                a.cut.approach_deg = angle;
                Next::To(Window::ViaPoints)
            }
            Window::ViaPoints => {
                let Some(any) = answer(
                    Confirm::new("Via points: insert any after this cut?")
                        .with_default(false)
                        .with_help_message("extra points the arm passes to go around obstacles")
                        .prompt(),
                )?
                else {
                    return Ok(Next::Back);
                };
                a.cut.via_after.clear();
                while any && a.cut.via_after.len() < MAX_VIA {
                    let Some(point) = ask(
                        &format!(
                            "Insert via point {} (x y z mm, roll pitch yaw deg; empty to end):",
                            a.cut.via_after.len() + 1
                        ),
                        "",
                        "",
                        |t| {
                            if t.is_empty() {
                                Ok(None)
                            } else {
                                pose(t).map(Some)
                            }
                        },
                    )?
                    else {
                        return Ok(Next::Back);
                    };
                    // An empty line ends the list.
                    let Some(point) = point else { break };
                    a.cut.via_after.push(point);
                }
                Next::To(Window::MoreCuts)
            }
            Window::MoreCuts => {
                let Some(more) = answer(Confirm::new("More cuts?").with_default(false).prompt())?
                else {
                    return Ok(Next::Back);
                };
                a.draft.cut.push(std::mem::take(&mut a.cut));
                if more {
                    Next::To(Window::SelectTool)
                } else {
                    Next::To(Window::Check)
                }
            }
            Window::Check => {
                let text = a.draft.to_toml();
                println!("Check and download:");
                // The draft names its model by its full path.
                match self.tools.plan(&text, "(the answers)", Path::new("/"))? {
                    Ok(planned) => {
                        for (s, p) in planned.made.plan.steps.iter().zip(&planned.made.steps) {
                            println!("  {:>3}  {:<13}  {}", s.number, s.action.keyword(), p.what);
                        }
                        println!("{}", planned.made.report);
                        self.planned = Some(planned);
                        let Some(pick) = answer(
                            Select::new(
                                "The plan passes its check:",
                                vec!["Save as…", "Add a cut", "Back"],
                            )
                            .raw_prompt(),
                        )?
                        else {
                            return Ok(Next::Back);
                        };
                        match pick.index {
                            0 => Next::To(Window::SaveAs),
                            1 => Next::To(Window::SelectTool),
                            _ => Next::Back,
                        }
                    }
                    Err(refusal) => {
                        if let Some(r) = &refusal.report {
                            println!("{r}");
                        }
                        println!("REFUSED: {refusal}");
                        let Some(pick) = answer(
                            Select::new(
                                "The plan cannot be made as asked:",
                                vec!["Back to change it", "Quit, nothing written"],
                            )
                            .raw_prompt(),
                        )?
                        else {
                            return Ok(Next::Back);
                        };
                        if pick.index == 0 {
                            Next::Back
                        } else {
                            return Err(anyhow!("plan new: nothing written"));
                        }
                    }
                }
            }
            Window::SaveAs => {
                let Some(out) = ask(
                    "Save as (the plan file):",
                    "plan.plan",
                    "the spec of these answers goes beside it, as .toml",
                    |t| {
                        if t.is_empty() {
                            Err("a file name, please".into())
                        } else {
                            Ok(from_here(t))
                        }
                    },
                )?
                else {
                    return Ok(Next::Back);
                };
                let planned = self.planned.as_ref().expect("checked before saving");
                let spec = out.with_extension("toml");
                planned.write(&out)?;
                write_whole(&spec, &a.draft.to_toml())?;
                println!(
                    "wrote {} and its spec {} (`hmctl plan make {} -o {}` makes it again)",
                    out.display(),
                    spec.display(),
                    spec.display(),
                    out.display()
                );
                Next::Saved
            }
        })
    }
}

/// Runs the wizard; true when a plan was saved.
pub fn run(config_dir: &Path) -> anyhow::Result<bool> {
    let mut wizard = Wizard {
        tools: Tools::load(config_dir)?,
        config_dir: config_dir.to_path_buf(),
        planned: None,
    };
    println!("The task planner (seed §2.3): Enter takes the default, Esc goes back one window, Ctrl-C leaves.");
    // Each window with the answers as they were when it opened: Esc restores them.
    let mut stack = vec![(Window::NewOpen, Answers::default())];
    while let Some((window, before)) = stack.last().cloned() {
        let mut answers = before;
        match wizard.window(window, &mut answers)? {
            Next::To(next) => stack.push((next, answers)),
            Next::Back => {
                stack.pop();
                if stack.is_empty() {
                    println!("plan new: nothing written");
                    return Ok(false);
                }
            }
            Next::Saved => return Ok(true),
        }
    }
    Ok(false)
}
