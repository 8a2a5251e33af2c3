//! Exhaustive breadth-first search of a grid domain: every state reachable within a number
//! of steps, with the fewest steps to each. It checks the paper's claims about the best
//! returns (§4.2: 8 on Key-Door-Treasure within 35 steps; §4.3: 11,600 on Toy Montezuma)
//! and finds the optimal routes drawn in Fig. 6.

use super::Env;
use super::grid::{ACTION_COUNT, GridEnv, GridState};
use protocol::Action;
use std::collections::{HashSet, VecDeque};

/// A state the search reached.
#[derive(Debug, Clone, Copy)]
pub struct Reached {
    /// The state, its `steps` counted from the search's start (the fewest that reach it).
    pub state: GridState,
    parent: usize,
    action: u32,
}

/// Every state reachable from a start; the first is the start.
#[derive(Debug)]
pub struct SearchTree {
    nodes: Vec<Reached>,
}

impl SearchTree {
    pub fn reached(&self) -> &[Reached] {
        &self.nodes
    }

    /// The reached state with the highest return, the fewest steps among equals.
    pub fn best(&self) -> &Reached {
        self.nodes
            .iter()
            .max_by_key(|n| (n.state.return_so_far, std::cmp::Reverse(n.state.steps)))
            .unwrap_or(&self.nodes[0])
    }

    /// The actions leading from the start to `reached` (an element of [`Self::reached`]).
    pub fn route_to(&self, reached: &Reached) -> Vec<u32> {
        let mut route = Vec::with_capacity(reached.state.steps as usize);
        let mut node = reached;
        while node.state.steps > 0 {
            route.push(node.action);
            node = &self.nodes[node.parent];
        }
        route.reverse();
        route
    }
}

/// Explores every action sequence of at most `max_steps` steps from `env`'s current state.
/// States are merged on everything the rules depend on (position, keys, objects taken,
/// return, end of episode), so the tree has one node per distinct state. The env's own
/// time limit still applies, counted from its current step.
pub fn search(env: &GridEnv, max_steps: usize) -> SearchTree {
    let key = |s: &GridState| GridState { steps: 0, ..*s };
    let start = env.state();
    let mut nodes = vec![Reached {
        state: GridState { steps: 0, ..start },
        parent: 0,
        action: 0,
    }];
    let mut seen = HashSet::from([key(&start)]);
    let mut queue = VecDeque::from([(0usize, env.clone())]);
    while let Some((index, here)) = queue.pop_front() {
        let steps = nodes[index].state.steps;
        if here.is_done() || steps as usize >= max_steps {
            continue;
        }
        for action in 0..ACTION_COUNT {
            let mut next = here.clone();
            if next.step(Action::Discrete(action)).is_err() {
                continue;
            }
            let state = next.state();
            if !seen.insert(key(&state)) {
                continue;
            }
            nodes.push(Reached {
                state: GridState {
                    steps: steps + 1,
                    ..state
                },
                parent: index,
                action,
            });
            queue.push_back((nodes.len() - 1, next));
        }
    }
    SearchTree { nodes }
}
