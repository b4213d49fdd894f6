//! The range rules of [`MeshOptions`]: what each number must be for the stages to mean
//! something. Every caller (the CLI, the service, a library user) gets the same rules, as the
//! pipeline checks them before it runs; the service adds its own resource limits on top.

use super::MeshOptions;

/// The most global subdivisions the pipeline makes: each multiplies the hexes by 8 (or 27),
/// and a fourth would take even a small skeleton past millions.
pub const MAX_SUBDIVISION_LEVELS: u32 = 3;
// The rule's text below says 3.
const _: () = assert!(MAX_SUBDIVISION_LEVELS == 3);

/// An option outside its range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("options.{field} = {value}: must be {rule}")]
pub struct OptionError {
    /// The option's path in the options document, e.g. `optimization.keep_threshold`.
    pub field: &'static str,
    /// The value given, as written in messages.
    pub value: String,
    /// What the value must be.
    pub rule: &'static str,
}

/// A real-valued rule.
#[derive(Clone, Copy)]
enum Rule {
    Positive,
    NonNegative,
    NonNegativeOff,
    /// ≥ 0, infinity included: an angle threshold above 180° that never applies.
    Threshold,
    Between(f64, f64, &'static str),
    Finite,
}

impl Rule {
    fn admits(self, v: f64) -> bool {
        if let Rule::Threshold = self {
            return v >= 0.0;
        }
        v.is_finite()
            && match self {
                Rule::Positive => v > 0.0,
                Rule::NonNegative | Rule::NonNegativeOff => v >= 0.0,
                Rule::Between(lo, hi, _) => (lo..=hi).contains(&v),
                Rule::Finite | Rule::Threshold => true,
            }
    }

    fn text(self) -> &'static str {
        match self {
            Rule::Positive => "a positive number",
            Rule::NonNegative => "a number ≥ 0",
            Rule::NonNegativeOff => "a number ≥ 0 (0: off)",
            Rule::Threshold => "a number ≥ 0 (degrees; above 180: never)",
            Rule::Between(_, _, text) => text,
            Rule::Finite => "a finite number",
        }
    }
}

const ANGLE: Rule = Rule::Between(0.0, 180.0, "between 0 and 180 (degrees)");

impl MeshOptions {
    /// Checks every option against its range; the first one outside it is named. Counts of
    /// sweeps and iterations have no upper bound here (a caller that shares its machine sets
    /// its own).
    pub fn check(&self) -> Result<(), OptionError> {
        if self.subdivision_levels > MAX_SUBDIVISION_LEVELS {
            return Err(OptionError {
                field: "subdivision_levels",
                value: self.subdivision_levels.to_string(),
                rule: "at most 3 (each level multiplies the hexes by 8, or 27 split in three)",
            });
        }
        if !matches!(self.subdivision_factor, 2 | 3) {
            return Err(OptionError {
                field: "subdivision_factor",
                value: self.subdivision_factor.to_string(),
                rule: "2 or 3 (each level splits a hex edge into that many parts)",
            });
        }
        if self.subdivision_factor == 3
            && self.subdivision_levels > 0
            && self.local_refinement.any()
        {
            return Err(OptionError {
                field: "subdivision_factor",
                value: self.subdivision_factor.to_string(),
                rule: "2 when local_refinement is on (its transitions are laid out for halved edges)",
            });
        }
        if let Some(retries) = self.pose_retries
            && retries > super::surface_job::MAX_POSE_RETRIES
        {
            return Err(OptionError {
                field: "pose_retries",
                value: retries.to_string(),
                rule: "at most 23 (the other rotations of the canonical pose that map its axes onto each other)",
            });
        }
        let (r, j, c, o, x) = (
            &self.resampling,
            &self.junctions,
            &self.connection,
            &self.optimization,
            &self.extraction,
        );
        let real = [
            ("resampling.sampling", r.sampling, Rule::Positive),
            ("resampling.clearance", r.clearance, Rule::NonNegative),
            (
                "resampling.sharp_bend_deg",
                r.sharp_bend_deg,
                Rule::Threshold,
            ),
            ("junctions.tight_angle_deg", j.tight_angle_deg, ANGLE),
            (
                "junctions.tight_angle_deg_degree_3",
                j.tight_angle_deg_degree_3,
                ANGLE,
            ),
            (
                "junctions.wide_angle_deg_degree_4",
                j.wide_angle_deg_degree_4,
                Rule::Threshold,
            ),
            (
                "connection.flat_threshold",
                c.flat_threshold,
                Rule::NonNegative,
            ),
            (
                "connection.cube_angle_deg",
                c.cube_angle_deg,
                Rule::Between(0.0, 90.0, "between 0 and 90 (degrees)"),
            ),
            (
                "local_refinement.max_hex_size",
                self.local_refinement.max_hex_size,
                Rule::NonNegativeOff,
            ),
            ("padding.thickness", self.padding.thickness, Rule::Finite),
            ("tube_blend", self.tube_blend, Rule::NonNegative),
            (
                "retry_below",
                self.retry_below.unwrap_or(0.0),
                Rule::Between(0.0, 1.0, "between 0 and 1 (a scaled Jacobian)"),
            ),
            (
                "optimization.keep_threshold",
                o.keep_threshold,
                Rule::Between(-1.0, 1.0, "between -1 and 1 (a scaled Jacobian)"),
            ),
            (
                "optimization.active_below",
                o.active_below,
                Rule::Between(-1.0, 1.0, "between -1 and 1 (a scaled Jacobian)"),
            ),
            (
                "optimization.finish_active_below",
                o.finish_active_below,
                Rule::Between(-1.0, 1.0, "between -1 and 1 (a scaled Jacobian)"),
            ),
            (
                "optimization.max_stretch",
                o.max_stretch,
                Rule::NonNegativeOff,
            ),
            (
                "extraction.laplacian_weight",
                x.laplacian_weight,
                Rule::Positive,
            ),
            (
                "extraction.velocity_weight",
                x.velocity_weight,
                Rule::NonNegative,
            ),
            (
                "extraction.medial_weight",
                x.medial_weight,
                Rule::NonNegative,
            ),
            ("extraction.fixed_weight", x.fixed_weight, Rule::NonNegative),
            ("extraction.min_edge_rel", x.min_edge_rel, Rule::NonNegative),
            ("extraction.flip_angle_deg", x.flip_angle_deg, ANGLE),
            (
                "extraction.area_ratio_stop",
                x.area_ratio_stop,
                Rule::NonNegative,
            ),
            (
                "extraction.area_variation_stop",
                x.area_variation_stop,
                Rule::NonNegative,
            ),
            ("extraction.prune_ratio", x.prune_ratio, Rule::NonNegative),
            ("extraction.merge_ratio", x.merge_ratio, Rule::NonNegative),
        ];
        for (field, value, rule) in real {
            if !rule.admits(value) {
                return Err(OptionError {
                    field,
                    value: value.to_string(),
                    rule: rule.text(),
                });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_presets_pass() {
        assert_eq!(MeshOptions::DEFAULT.check(), Ok(()));
        assert_eq!(MeshOptions::COARSE.check(), Ok(()));
        let unsplit = MeshOptions {
            junctions: crate::skeleton::SplitOptions::OFF,
            ..MeshOptions::DEFAULT
        };
        assert_eq!(unsplit.check(), Ok(()));
    }

    /// Each rule refuses a value just outside it, naming the field, and admits its edges.
    #[test]
    fn each_rule_names_its_field() {
        type Set = fn(&mut MeshOptions);
        let refused: [(&str, Set); 35] = [
            ("pose_retries", |o| {
                o.pose_retries = Some(crate::pipeline::MAX_POSE_RETRIES + 1)
            }),
            ("subdivision_levels", |o| {
                o.subdivision_levels = MAX_SUBDIVISION_LEVELS + 1
            }),
            ("subdivision_factor", |o| o.subdivision_factor = 1),
            ("subdivision_factor", |o| o.subdivision_factor = 4),
            ("subdivision_factor", |o| {
                o.subdivision_factor = 3;
                o.local_refinement.branches = vec![0];
            }),
            ("resampling.sampling", |o| o.resampling.sampling = 0.0),
            ("resampling.sampling", |o| o.resampling.sampling = f64::NAN),
            ("resampling.clearance", |o| o.resampling.clearance = -0.1),
            ("resampling.sharp_bend_deg", |o| {
                o.resampling.sharp_bend_deg = -1.0
            }),
            ("junctions.tight_angle_deg", |o| {
                o.junctions.tight_angle_deg = 181.0
            }),
            ("junctions.tight_angle_deg_degree_3", |o| {
                o.junctions.tight_angle_deg_degree_3 = -1.0
            }),
            ("junctions.wide_angle_deg_degree_4", |o| {
                o.junctions.wide_angle_deg_degree_4 = f64::NAN
            }),
            ("connection.flat_threshold", |o| {
                o.connection.flat_threshold = -1e-9
            }),
            ("connection.cube_angle_deg", |o| {
                o.connection.cube_angle_deg = 90.5
            }),
            ("local_refinement.max_hex_size", |o| {
                o.local_refinement.max_hex_size = -1.0
            }),
            ("padding.thickness", |o| o.padding.thickness = f64::NAN),
            ("tube_blend", |o| o.tube_blend = -0.5),
            ("retry_below", |o| o.retry_below = Some(1.5)),
            ("retry_below", |o| o.retry_below = Some(-0.1)),
            ("optimization.keep_threshold", |o| {
                o.optimization.keep_threshold = 1.1
            }),
            ("optimization.active_below", |o| {
                o.optimization.active_below = -2.0
            }),
            ("optimization.finish_active_below", |o| {
                o.optimization.finish_active_below = 1.5
            }),
            ("optimization.max_stretch", |o| {
                o.optimization.max_stretch = -1.0
            }),
            ("extraction.laplacian_weight", |o| {
                o.extraction.laplacian_weight = 0.0
            }),
            ("extraction.velocity_weight", |o| {
                o.extraction.velocity_weight = -1.0
            }),
            ("extraction.medial_weight", |o| {
                o.extraction.medial_weight = -1.0
            }),
            ("extraction.fixed_weight", |o| {
                o.extraction.fixed_weight = -1.0
            }),
            ("extraction.min_edge_rel", |o| {
                o.extraction.min_edge_rel = -1.0
            }),
            ("extraction.flip_angle_deg", |o| {
                o.extraction.flip_angle_deg = 200.0
            }),
            ("extraction.area_ratio_stop", |o| {
                o.extraction.area_ratio_stop = -1.0
            }),
            ("extraction.area_variation_stop", |o| {
                o.extraction.area_variation_stop = -1.0
            }),
            ("extraction.prune_ratio", |o| {
                o.extraction.prune_ratio = -1.0
            }),
            ("extraction.merge_ratio", |o| {
                o.extraction.merge_ratio = -1.0
            }),
            ("extraction.merge_ratio", |o| {
                o.extraction.merge_ratio = f64::NEG_INFINITY
            }),
            ("connection.cube_angle_deg", |o| {
                o.connection.cube_angle_deg = -0.5
            }),
        ];
        for (field, set) in refused {
            let mut opts = MeshOptions::DEFAULT;
            set(&mut opts);
            let err = opts.check().expect_err(field);
            assert_eq!(err.field, field);
            assert!(err.to_string().starts_with(&format!("options.{field} = ")));
        }
        let admitted: [Set; 13] = [
            |o| o.pose_retries = Some(crate::pipeline::MAX_POSE_RETRIES),
            |o| o.pose_retries = Some(0),
            |o| o.subdivision_levels = MAX_SUBDIVISION_LEVELS,
            |o| o.subdivision_factor = 3,
            |o| {
                // Without subdivision the factor means nothing.
                o.subdivision_factor = 3;
                o.subdivision_levels = 0;
                o.local_refinement.max_hex_size = 1.0;
            },
            |o| o.connection.cube_angle_deg = 90.0,
            |o| o.connection.cube_angle_deg = 0.0,
            |o| o.retry_below = Some(1.0),
            |o| o.retry_below = Some(0.0),
            |o| o.local_refinement.max_hex_size = 0.0,
            |o| o.junctions.wide_angle_deg_degree_4 = 200.0,
            |o| o.resampling.sharp_bend_deg = f64::INFINITY,
            |o| o.optimization.keep_threshold = -1.0,
        ];
        for set in admitted {
            let mut opts = MeshOptions::DEFAULT;
            set(&mut opts);
            assert_eq!(opts.check(), Ok(()), "{opts:?}");
        }
    }

    #[test]
    fn the_message_says_what_and_where() {
        let opts = MeshOptions {
            tube_blend: -1.0,
            ..MeshOptions::DEFAULT
        };
        assert_eq!(
            opts.check().map_err(|e| e.to_string()),
            Err("options.tube_blend = -1: must be a number ≥ 0".to_string())
        );
    }
}
