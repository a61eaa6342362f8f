//! Cluster → track association: centroid gating + greedy global nearest neighbour.
//!
//! Rule: every (track, observation) pair whose centroid distance is at most `gate` (metres,
//! `track.gate`) is a candidate; candidates are taken in increasing distance (ties: lower
//! track index, then lower observation index) and a pair is accepted when neither its track
//! nor its observation is taken yet. Observations left over start new tracks; tracks left over
//! are unseen this frame.
//!
//! Why greedy and not Hungarian: the two differ only when two tracks and two observations are
//! all within the gate of each other *and* the cheapest pair is not part of the cheapest total
//! assignment. On a work surface the segmentation's cluster tolerance (2 cm) is below the gate
//! (5 cm), and objects whose centroids are that close are usually one cluster; frame-to-frame
//! jitter of a still object is millimetres. Greedy is deterministic, O(n·m log(n·m)), never
//! pairs outside the gate, and always pairs an object with its nearest track when that track is
//! the object's nearest too (the common case), which is what keeps ids stable.

/// The result of [`associate`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Assignment {
    /// For each observation, the index of the track it joins (None: a new track).
    pub observation_track: Vec<Option<usize>>,
    /// For each track, the index of the observation it got (None: unseen this frame).
    pub track_observation: Vec<Option<usize>>,
}

/// Associate observation centroids to track centroids, see the module docs. Non-finite
/// coordinates never match anything.
pub fn associate(tracks: &[[f32; 3]], observations: &[[f32; 3]], gate: f32) -> Assignment {
    let gate2 = (gate as f64) * (gate as f64);
    let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
    for (t, tp) in tracks.iter().enumerate() {
        for (o, op) in observations.iter().enumerate() {
            let d2: f64 = (0..3)
                .map(|i| {
                    let d = tp[i] as f64 - op[i] as f64;
                    d * d
                })
                .sum();
            if d2.is_finite() && d2 <= gate2 {
                pairs.push((d2, t, o));
            }
        }
    }
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    let mut observation_track = vec![None; observations.len()];
    let mut track_observation = vec![None; tracks.len()];
    for (_, t, o) in pairs {
        if track_observation[t].is_none() && observation_track[o].is_none() {
            track_observation[t] = Some(o);
            observation_track[o] = Some(t);
        }
    }
    Assignment {
        observation_track,
        track_observation,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_pairs_win_and_gate_rejects() {
        let tracks = [[0.0, 0.0, 1.0], [0.1, 0.0, 1.0]];
        let obs = [[0.102, 0.0, 1.0], [0.003, 0.0, 1.0], [0.5, 0.0, 1.0]];
        let a = associate(&tracks, &obs, 0.05);
        assert_eq!(a.observation_track, vec![Some(1), Some(0), None]);
        assert_eq!(a.track_observation, vec![Some(1), Some(0)]);
    }

    #[test]
    fn one_track_takes_only_one_observation() {
        let tracks = [[0.0, 0.0, 1.0]];
        let obs = [[0.01, 0.0, 1.0], [0.005, 0.0, 1.0]];
        let a = associate(&tracks, &obs, 0.05);
        assert_eq!(a.observation_track, vec![None, Some(0)]);
    }

    #[test]
    fn nan_never_matches() {
        let a = associate(&[[0.0, 0.0, 1.0]], &[[f32::NAN, 0.0, 1.0]], 0.05);
        assert_eq!(a.observation_track, vec![None]);
    }
}
