//! Which of the lab's processes are down, from what any process can see without waiting: the
//! nodes alive in the instance ([`nodes`]), the processes registered in it ([`members`]), and
//! whether the watcher holds a fresh sample of the process's own.
//!
//! A process is *down* when the operator depends on it and nothing shows it running. The
//! operator always depends on the servo and the executive; on any other process once it has run
//! in this lab: it registered and did not stop by itself (it was killed, or crashed). A process
//! that never ran here is absent, not down: a lab without a sensor head is a lab, not a fault.
//!
//! A live node shows a process running, and so does a fresh sample of its topic (whoever
//! publishes the executive's mode is, for the mini-master's screens, the executive).

use crate::{members, nodes, IpcError, NodeInfo, NodeLiveness};

/// One process of the lab as the watchers know it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Process {
    /// Its node's name (`hmctr_assist`).
    pub node: &'static str,
    /// Its binary, as the operator knows it (`hmctr-assist`).
    pub binary: &'static str,
    /// Its name on the mini-master's LCD.
    pub short: &'static str,
    /// Nothing works without it: down whenever it is not running, whether it ran or not.
    pub essential: bool,
}

pub const SERVO: Process = Process {
    node: "hmctr_servo",
    binary: "hmctr-servo",
    short: "SERVO",
    essential: true,
};
pub const EXECUTIVE: Process = Process {
    node: "hmctr_executive",
    binary: "hmctr-executive",
    short: "EXEC",
    essential: true,
};
pub const MINIMASTER: Process = Process {
    node: "hmctr_minimaster",
    binary: "hmctr-minimaster",
    short: "MASTER",
    essential: false,
};
pub const ASSIST: Process = Process {
    node: "hmctr_assist",
    binary: "hmctr-assist",
    short: "ASSIST",
    essential: false,
};
pub const SENSOR_HEAD: Process = Process {
    node: "hmctr_sensor_head",
    binary: "hmctr-sensor-head",
    short: "HEAD",
    essential: false,
};
pub const AUTOSCAN: Process = Process {
    node: "hmctr_autoscan",
    binary: "hmctr-autoscan",
    short: "SCAN",
    essential: false,
};

/// Every process of the lab.
pub const ALL: [Process; 6] = [SERVO, EXECUTIVE, MINIMASTER, ASSIST, SENSOR_HEAD, AUTOSCAN];

/// The lab's nodes and registrations at one moment.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Census {
    alive: Vec<String>,
    registered: Vec<String>,
}

impl Census {
    /// Looks at `instance` now: a directory listing and a lock test per node, no waiting.
    pub fn take(instance: &str) -> Result<Census, IpcError> {
        Ok(Census::new(&nodes(instance)?, members(instance)?))
    }

    /// From a node list and the registered node names.
    pub fn new(nodes: &[NodeInfo], registered: Vec<String>) -> Census {
        Census {
            alive: nodes
                .iter()
                .filter(|n| n.state == NodeLiveness::Alive)
                .map(|n| n.name.clone())
                .collect(),
            registered,
        }
    }

    /// Whether `p`'s node is alive.
    pub fn alive(&self, p: &Process) -> bool {
        self.alive.iter().any(|n| n == p.node)
    }

    /// Whether `p` has run in this lab and not stopped by itself.
    pub fn registered(&self, p: &Process) -> bool {
        self.registered.iter().any(|n| n == p.node)
    }

    /// Whether `p` is down; `fresh_sample`: the watcher holds a fresh sample of `p`'s own.
    pub fn is_down(&self, p: &Process, fresh_sample: bool) -> bool {
        let depended_on = p.essential || self.registered(p);
        let running = self.alive(p) || fresh_sample;
        depended_on && !running
    }

    /// The processes of `watched` that are down, in that order.
    pub fn down<'a>(
        &self,
        watched: &'a [Process],
        fresh_sample: impl Fn(&Process) -> bool,
    ) -> Vec<&'a Process> {
        watched
            .iter()
            .filter(|p| self.is_down(p, fresh_sample(p)))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn node(name: &str, state: NodeLiveness) -> NodeInfo {
        NodeInfo {
            name: name.into(),
            state,
        }
    }

    fn census(alive: &[&str], registered: &[&str]) -> Census {
        let nodes: Vec<NodeInfo> = alive.iter().map(|n| node(n, NodeLiveness::Alive)).collect();
        Census::new(&nodes, registered.iter().map(|s| s.to_string()).collect())
    }

    #[test]
    fn a_full_lab_has_nothing_down() {
        let names: Vec<&str> = ALL.iter().map(|p| p.node).collect();
        assert!(census(&names, &names).down(&ALL, |_| false).is_empty());
    }

    #[test]
    fn a_killed_process_is_down_until_it_is_back() {
        // Killed: still registered, no node.
        let c = census(&["hmctr_servo", "hmctr_executive"], &["hmctr_assist"]);
        assert_eq!(c.down(&ALL, |_| false), vec![&ASSIST]);
        // Restarted: registered and alive.
        let c = census(
            &["hmctr_servo", "hmctr_executive", "hmctr_assist"],
            &["hmctr_assist"],
        );
        assert!(c.down(&ALL, |_| false).is_empty());
    }

    #[test]
    fn a_process_that_never_ran_or_stopped_by_itself_is_absent_not_down() {
        let c = census(&["hmctr_servo", "hmctr_executive"], &["hmctr_servo"]);
        assert!(c.down(&ALL, |_| false).is_empty());
    }

    #[test]
    fn the_servo_and_the_executive_are_down_whenever_they_do_not_run() {
        let c = census(&[], &[]);
        assert_eq!(c.down(&ALL, |_| false), vec![&SERVO, &EXECUTIVE]);
    }

    #[test]
    fn a_dead_node_is_not_a_running_process() {
        let nodes = [
            node("hmctr_servo", NodeLiveness::Alive),
            node("hmctr_executive", NodeLiveness::Dead),
            node("hmctr_autoscan", NodeLiveness::Inaccessible),
        ];
        let c = Census::new(&nodes, vec!["hmctr_autoscan".into()]);
        assert_eq!(c.down(&ALL, |_| false), vec![&EXECUTIVE, &AUTOSCAN]);
    }

    #[test]
    fn a_fresh_sample_shows_a_process_running_without_its_node() {
        // A stand-in publishes the executive's mode (a test, a replay): not down.
        let c = census(&["hmctr_servo"], &[]);
        assert!(c.down(&ALL, |p| *p == EXECUTIVE).is_empty());
        assert_eq!(c.down(&ALL, |_| false), vec![&EXECUTIVE]);
    }

    #[test]
    fn names_are_matched_whole() {
        // The sensor head's camera thread has a node of its own; it is not the service.
        let c = census(&["hmctr_sensor_head_stereo"], &["hmctr_sensor_head"]);
        assert!(c.down(&[SENSOR_HEAD], |_| false) == vec![&SENSOR_HEAD]);
    }
}
