//! Artifact slots shared between stages, with their Arrow schemas. Column
//! names carry their units; README.md lists them.

use crate::pipeline::Slot;
use arrow_schema::{DataType, Field, Schema, SchemaRef};
use std::sync::Arc;

fn schema(fields: &[(&str, DataType)]) -> SchemaRef {
    Arc::new(Schema::new(fields.iter().map(|(n, t)| Field::new(*n, t.clone(), false)).collect::<Vec<_>>()))
}

/// One row per particle, sorted by id.
pub const PARTICLES: Slot = Slot {
    name: "particles",
    doc: "packed bed: particle_id, centre x/y/z and radius, sorted by id (from `import` of a file with temperatures, a sixth column `temperature_k` (Float64), each particle's temperature)",
    optional: false,
    schema: || {
        schema(&[
            ("particle_id", DataType::UInt32),
            ("x_m", DataType::Float64),
            ("y_m", DataType::Float64),
            ("z_m", DataType::Float64),
            ("radius_m", DataType::Float64),
        ])
    },
};

/// The `particles` artifact with its optional column `temperature_k`: the
/// same slot (name), written by `import` when the bed file carries a
/// temperature per particle.
pub const PARTICLES_WITH_TEMPERATURE: Slot = Slot {
    schema: || {
        schema(&[
            ("particle_id", DataType::UInt32),
            ("x_m", DataType::Float64),
            ("y_m", DataType::Float64),
            ("z_m", DataType::Float64),
            ("radius_m", DataType::Float64),
            ("temperature_k", DataType::Float64),
        ])
    },
    ..PARTICLES
};

/// Bulk optical constants, one row.
pub const OPTICS_BULK: Slot = Slot {
    name: "optics_bulk",
    doc: "bulk optics at the laser wavelength: n + iκ, α = 4πκ/λ, volume scattering σ_s and g, albedo, TIR angle",
    optional: false,
    schema: || {
        schema(&[
            ("wavelength_m", DataType::Float64),
            ("n", DataType::Float64),
            ("kappa", DataType::Float64),
            ("absorption_coeff_per_m", DataType::Float64),
            ("scattering_coeff_per_m", DataType::Float64),
            ("asymmetry_g", DataType::Float64),
            ("single_scatter_albedo", DataType::Float64),
            ("critical_angle_rad", DataType::Float64),
        ])
    },
};

/// Fresnel reflectances against incidence angle, both directions.
pub const FRESNEL: Slot = Slot {
    name: "fresnel",
    doc: "Fresnel R_s, R_p and unpolarised R against the incidence angle, outside→inside and inside→outside",
    optional: false,
    schema: || {
        schema(&[
            ("angle_rad", DataType::Float64),
            ("r_s_in", DataType::Float64),
            ("r_p_in", DataType::Float64),
            ("r_in", DataType::Float64),
            ("r_s_out", DataType::Float64),
            ("r_p_out", DataType::Float64),
            ("r_out", DataType::Float64),
        ])
    },
};

/// Mie and geometric-optics efficiencies per size class.
pub const PARTICLE_OPTICS: Slot = Slot {
    name: "particle_optics",
    doc: "per size class: radius, size parameter x = 2πa/λ, Mie Q_ext/Q_sca/Q_abs/g, geometric Q_abs and the Mie/geometric ratio",
    optional: false,
    schema: || {
        schema(&[
            ("radius_m", DataType::Float64),
            ("size_parameter", DataType::Float64),
            ("number_fraction", DataType::Float64),
            ("count", DataType::UInt64),
            ("q_ext", DataType::Float64),
            ("q_sca", DataType::Float64),
            ("q_abs", DataType::Float64),
            ("g", DataType::Float64),
            ("q_abs_geometric", DataType::Float64),
            ("q_abs_ratio", DataType::Float64),
        ])
    },
};

/// Scalar results of a deposition, one row.
pub const PACKING_SUMMARY: Slot = Slot {
    name: "packing_summary",
    doc: "deposition results: bulk solid fraction, coordination, max overlap, settling time and whether settled, steps, time steps",
    optional: false,
    schema: || {
        schema(&[
            ("particle_count_inserted", DataType::UInt32),
            ("particle_count", DataType::UInt32),
            ("bulk_solid_fraction", DataType::Float64),
            ("bulk_z_lo_m", DataType::Float64),
            ("bulk_z_hi_m", DataType::Float64),
            ("surface_height_m", DataType::Float64),
            ("mean_coordination_number", DataType::Float64),
            ("max_overlap_over_radius", DataType::Float64),
            ("settle_time_s", DataType::Float64),
            ("settled", DataType::Boolean),
            ("step_count", DataType::UInt64),
            ("neighbour_rebuilds", DataType::UInt64),
            ("time_step_s", DataType::Float64),
            ("rayleigh_time_step_s", DataType::Float64),
            ("real_rayleigh_time_step_s", DataType::Float64),
            ("simulation_youngs_modulus_pa", DataType::Float64),
            ("damping_constant", DataType::Float64),
            ("insertion_column_height_m", DataType::Float64),
            ("insertion_fallbacks", DataType::UInt32),
            ("mean_diameter_m", DataType::Float64),
            ("final_max_speed_m_per_s", DataType::Float64),
        ])
    },
};

/// Solid fraction in height bins.
pub const PACKING_PROFILE: Slot = Slot {
    name: "packing_profile",
    doc: "solid fraction of the kept bed in horizontal slabs (exact sphere–slab volumes)",
    optional: false,
    schema: || schema(&[("z_lo_m", DataType::Float64), ("z_hi_m", DataType::Float64), ("solid_fraction", DataType::Float64)]),
};

/// The periodic domain of a bed, one row.
pub const DOMAIN: Slot = Slot {
    name: "domain",
    doc: "the bed's domain: periodic box lengths in x and y (the floor, the substrate, is the plane z = 0), and the Young's modulus under which the bed's contact overlaps were produced (pack: its softened simulation modulus; import: `import.contact_youngs_modulus_pa`, by default the material's real modulus); downstream stages rescale overlaps from it to the real modulus",
    optional: false,
    schema: || {
        schema(&[("box_x_m", DataType::Float64), ("box_y_m", DataType::Float64), ("contact_youngs_modulus_pa", DataType::Float64)])
    },
};

/// Sparse per-particle absorption map.
pub const ABSORPTION_MAP: Slot = Slot {
    name: "absorption_map",
    doc: "fraction of the beam power absorbed by each particle at each beam position; sparse, sorted by (position_index, particle_id)",
    optional: false,
    schema: || {
        schema(&[
            ("position_index", DataType::UInt32),
            ("particle_id", DataType::UInt32),
            ("absorbed_fraction", DataType::Float64),
        ])
    },
};

/// Energy ledger per beam position.
pub const ABSORB_SUMMARY: Slot = Slot {
    name: "absorb_summary",
    doc: "per beam position: beam axis x/y and the ledger absorbed + reflected + transmitted + capped + roulette_balance = 1, each with its Monte Carlo standard error",
    optional: false,
    schema: || {
        schema(&[
            ("position_index", DataType::UInt32),
            ("x_m", DataType::Float64),
            ("y_m", DataType::Float64),
            ("rays", DataType::UInt64),
            ("absorbed", DataType::Float64),
            ("absorbed_std_err", DataType::Float64),
            ("reflected", DataType::Float64),
            ("reflected_std_err", DataType::Float64),
            ("transmitted", DataType::Float64),
            ("transmitted_std_err", DataType::Float64),
            ("capped", DataType::Float64),
            ("capped_std_err", DataType::Float64),
            ("roulette_balance", DataType::Float64),
            ("roulette_balance_std_err", DataType::Float64),
        ])
    },
};

/// Absorbed power against depth.
pub const ABSORPTION_DEPTH_PROFILE: Slot = Slot {
    name: "absorption_depth_profile",
    doc: "fraction of the beam power absorbed in depth bins below the top of the bed, per beam position",
    optional: false,
    schema: || {
        schema(&[
            ("position_index", DataType::UInt32),
            ("bin_index", DataType::UInt32),
            ("depth_top_m", DataType::Float64),
            ("depth_bottom_m", DataType::Float64),
            ("absorbed_fraction", DataType::Float64),
        ])
    },
};

/// Temperatures at the output times.
pub const THERMAL_FRAMES: Slot = Slot {
    name: "thermal_frames",
    doc: "per output time and particle: temperature, melt fraction and enthalpy relative to the preheat temperature; sorted by (frame_index, particle_id)",
    optional: false,
    schema: || {
        schema(&[
            ("frame_index", DataType::UInt32),
            ("time_s", DataType::Float64),
            ("particle_id", DataType::UInt32),
            ("temperature_k", DataType::Float64),
            ("melt_fraction", DataType::Float64),
            ("enthalpy_j", DataType::Float64),
        ])
    },
};

/// Cumulative energy ledger of the heat stage.
pub const ENERGY_LEDGER: Slot = Slot {
    name: "energy_ledger",
    doc: "per output time, cumulative since t = 0: laser input, sensible and latent energy stored, convection and radiation losses, heat in through the bottom, imbalance = stored − (laser − losses + bottom)",
    optional: false,
    schema: || {
        schema(&[
            ("frame_index", DataType::UInt32),
            ("time_s", DataType::Float64),
            ("laser_input_j", DataType::Float64),
            ("sensible_stored_j", DataType::Float64),
            ("latent_stored_j", DataType::Float64),
            ("convection_loss_j", DataType::Float64),
            ("radiation_loss_j", DataType::Float64),
            ("bottom_flux_j", DataType::Float64),
            ("imbalance_j", DataType::Float64),
        ])
    },
};

/// Per-particle peak temperature.
pub const PEAK_TEMPERATURE: Slot = Slot {
    name: "peak_temperature",
    doc: "per particle: highest temperature, when it was reached, time at or above the melting onset (NaN without phase change), final melt fraction",
    optional: false,
    schema: || {
        schema(&[
            ("particle_id", DataType::UInt32),
            ("t_max_k", DataType::Float64),
            ("time_of_max_s", DataType::Float64),
            ("time_above_melt_onset_s", DataType::Float64),
            ("final_melt_fraction", DataType::Float64),
        ])
    },
};

/// Melt-pool extent against time (the `analyze` stage; definitions in
/// `analysis::track`).
pub const MELT_POOL: Slot = Slot {
    name: "melt_pool",
    doc: "per output time: particles with melt fraction above the threshold, melt-pool depth below the bed surface, width across and length along the track, molten volume Σ V·f, hottest particle",
    optional: false,
    schema: || {
        schema(&[
            ("frame_index", DataType::UInt32),
            ("time_s", DataType::Float64),
            ("molten_particles", DataType::UInt32),
            ("depth_m", DataType::Float64),
            ("width_m", DataType::Float64),
            ("length_m", DataType::Float64),
            ("molten_volume_m3", DataType::Float64),
            ("max_temperature_k", DataType::Float64),
        ])
    },
};

/// Peak temperature along the scan line.
pub const TRACK_PROFILE: Slot = Slot {
    name: "track_profile",
    doc: "peak temperature of the particles near the scan line, binned along the scan direction (count, maximum, mean; NaN in an empty bin)",
    optional: false,
    schema: || {
        schema(&[
            ("bin_index", DataType::UInt32),
            ("along_track_lo_m", DataType::Float64),
            ("along_track_hi_m", DataType::Float64),
            ("particles", DataType::UInt32),
            ("peak_temperature_max_k", DataType::Float64),
            ("peak_temperature_mean_k", DataType::Float64),
        ])
    },
};

/// Per-particle melting history.
pub const MELT_HISTORY: Slot = Slot {
    name: "melt_history",
    doc: "every particle that melted at all: track coordinates, depth below the surface, peak temperature, largest and final melt fraction, time at or above the melting onset; sorted by id",
    optional: false,
    schema: || {
        schema(&[
            ("particle_id", DataType::UInt32),
            ("along_track_m", DataType::Float64),
            ("across_track_m", DataType::Float64),
            ("depth_below_surface_m", DataType::Float64),
            ("t_max_k", DataType::Float64),
            ("max_melt_fraction", DataType::Float64),
            ("final_melt_fraction", DataType::Float64),
            ("time_above_melt_onset_s", DataType::Float64),
        ])
    },
};

/// The heat-affected zone.
pub const HEAT_AFFECTED_ZONE: Slot = Slot {
    name: "heat_affected_zone",
    doc: "particles whose peak temperature rose more than the threshold above their temperature at t = 0: track coordinates, depth of the centre below the surface, radius, rise; sorted by id",
    optional: false,
    schema: || {
        schema(&[
            ("particle_id", DataType::UInt32),
            ("along_track_m", DataType::Float64),
            ("across_track_m", DataType::Float64),
            ("depth_below_surface_m", DataType::Float64),
            ("radius_m", DataType::Float64),
            ("temperature_rise_k", DataType::Float64),
        ])
    },
};

/// The headline numbers of a scene, one row.
pub const ANALYZE_SUMMARY: Slot = Slot {
    name: "analyze_summary",
    doc: "headline numbers: peak temperature, largest melt-pool depth/width/length and molten volume, particles melted, heat-affected zone, mean absorptance, laser input and ledger imbalance",
    optional: false,
    schema: || {
        schema(&[
            ("particles", DataType::UInt32),
            ("frames", DataType::UInt32),
            ("surface_height_m", DataType::Float64),
            ("scan_length_m", DataType::Float64),
            ("peak_temperature_k", DataType::Float64),
            ("max_melt_depth_m", DataType::Float64),
            ("max_melt_width_m", DataType::Float64),
            ("max_melt_length_m", DataType::Float64),
            ("time_of_max_melt_depth_s", DataType::Float64),
            ("max_molten_volume_m3", DataType::Float64),
            ("particles_melted", DataType::UInt32),
            ("particles_partly_melted", DataType::UInt32),
            ("max_time_above_melt_onset_s", DataType::Float64),
            ("haz_particles", DataType::UInt32),
            ("haz_depth_m", DataType::Float64),
            ("mean_absorptance", DataType::Float64),
            ("laser_input_j", DataType::Float64),
            ("ledger_imbalance_j", DataType::Float64),
            ("ledger_imbalance_over_laser", DataType::Float64),
        ])
    },
};

/// Necks of the `sintering` effect of `heat` (optional: written only with the effect on).
pub const NECKS: Slot = Slot {
    name: "necks",
    doc: "per output frame and contact with a neck (θ > 0): the two particle ids (smaller first), neck radius and neck half-angle θ; sorted by (frame_index, particle_i, particle_j); written only with the `sintering` effect",
    optional: true,
    schema: || {
        schema(&[
            ("frame_index", DataType::UInt32),
            ("particle_i", DataType::UInt32),
            ("particle_j", DataType::UInt32),
            ("neck_radius_m", DataType::Float64),
            ("theta_rad", DataType::Float64),
        ])
    },
};

/// Centres of every particle at every output frame under the `mechanics` effect of `heat` (optional).
pub const PARTICLE_POSITIONS: Slot = Slot {
    name: "particle_positions",
    doc: "per output frame and particle: the centre (x, y wrapped into the box) and the displacement from the initial bed; sorted by (frame_index, particle_id); written only with the `mechanics` effect",
    optional: true,
    schema: || {
        schema(&[
            ("frame_index", DataType::UInt32),
            ("time_s", DataType::Float64),
            ("particle_id", DataType::UInt32),
            ("x_m", DataType::Float64),
            ("y_m", DataType::Float64),
            ("z_m", DataType::Float64),
            ("displacement_m", DataType::Float64),
        ])
    },
};

/// Densification of the heated region under the `mechanics` effect of `heat` (optional).
pub const DENSIFICATION: Slot = Slot {
    name: "densification",
    doc: "per output frame: the heated region (the particles that sintered: a grown neck at the end of the run), its envelope solid fraction (sphere volume over the volume within 2R of its centres, above the floor, counted on voxels of a quarter of its mean radius) and the mean and largest displacement of its particles from the initial bed; sorted by frame_index; written only with the `mechanics` effect",
    optional: true,
    schema: || {
        schema(&[
            ("frame_index", DataType::UInt32),
            ("time_s", DataType::Float64),
            ("heated_particles", DataType::UInt32),
            ("solid_fraction", DataType::Float64),
            ("mean_displacement_m", DataType::Float64),
            ("max_displacement_m", DataType::Float64),
        ])
    },
};
