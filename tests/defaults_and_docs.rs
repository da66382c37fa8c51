//! Defaults live in code only: the committed `stages/defaults/*.toml` and the
//! README's schema section are generated from it, and these tests keep them equal.

use pbfsim::pipeline::Scene;
use pbfsim::stages::{defaults_toml, registry, schemas_markdown};
use std::path::Path;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

#[test]
fn committed_defaults_equal_the_code() {
    for stage in registry() {
        let path = Path::new(ROOT).join("stages/defaults").join(format!("{}.toml", stage.name()));
        let committed = std::fs::read_to_string(&path)
            .unwrap_or_else(|_| panic!("missing {}; run `pbfsim defaults {} > {}`", path.display(), stage.name(), path.display()));
        assert_eq!(
            committed,
            defaults_toml(stage),
            "{} is stale; regenerate it with `pbfsim defaults {}`",
            path.display(),
            stage.name()
        );
    }
}

#[test]
fn defaults_files_load_to_the_same_keys_as_no_overrides() {
    let reg = registry();
    let dir = tempfile::tempdir().unwrap();
    let material = format!("[material]\nfile = \"{ROOT}/data/materials/pa12.toml\"\n");
    let mut with_defaults = format!("stages = [\"absorb\"]\n{material}");
    // `import` has no usable default (its file is required), so it is left out.
    for stage in reg.iter().filter(|s| s.name() != "import") {
        with_defaults.push_str(&defaults_toml(*stage));
        with_defaults.push('\n');
    }
    let a = dir.path().join("a.toml");
    let b = dir.path().join("b.toml");
    std::fs::write(&a, with_defaults).unwrap();
    std::fs::write(&b, format!("stages = [\"absorb\"]\n{material}")).unwrap();
    let (sa, sb) = (Scene::load(&a, &reg).unwrap(), Scene::load(&b, &reg).unwrap());
    assert_eq!(sa.plan.len(), sb.plan.len());
    for i in 0..sa.plan.len() {
        assert_eq!(sa.key_bytes(i), sb.key_bytes(i), "stage {}", sa.plan[i].stage.name());
    }
}

#[test]
fn readme_schema_section_equals_the_code() {
    let readme = std::fs::read_to_string(Path::new(ROOT).join("README.md")).unwrap();
    let begin = readme.find("<!-- schemas:begin -->\n").expect("schemas:begin marker") + "<!-- schemas:begin -->\n".len();
    let end = readme.find("<!-- schemas:end -->").expect("schemas:end marker");
    assert_eq!(&readme[begin..end], schemas_markdown(), "README schema section is stale; regenerate with `pbfsim schemas`");
}

#[test]
fn every_column_name_carries_a_unit_or_is_dimensionless() {
    // Columns without a unit suffix must be counts, ids, indices or named
    // dimensionless quantities.
    let dimensionless = [
        "particle_id", "particle_i", "particle_j", "position_index", "bin_index", "count", "rays", "particle_count", "particle_count_inserted",
        "step_count", "neighbour_rebuilds", "insertion_fallbacks", "n", "kappa", "asymmetry_g", "single_scatter_albedo",
        "size_parameter", "number_fraction", "q_ext", "q_sca", "q_abs", "g", "q_abs_geometric", "q_abs_ratio",
        "solid_fraction", "bulk_solid_fraction", "mean_coordination_number", "max_overlap_over_radius",
        "damping_constant", "absorbed", "absorbed_std_err", "reflected", "reflected_std_err", "transmitted",
        "transmitted_std_err", "capped", "capped_std_err", "roulette_balance", "roulette_balance_std_err",
        "absorbed_fraction", "r_s_in", "r_p_in", "r_in", "r_s_out", "r_p_out", "r_out",
        "frame_index", "melt_fraction", "final_melt_fraction", "molten_particles", "settled", "frames", "particles", "max_melt_fraction", "haz_particles", "ledger_imbalance_over_laser", "mean_absorptance", "particles_melted", "particles_partly_melted", "heated_particles",
    ];
    for stage in registry() {
        for slot in stage.outputs() {
            for f in (slot.schema)().fields() {
                let name = f.name();
                let has_unit = pbfsim::pipeline::units::suffix_of(name).is_some_and(|u| u.is_si());
                assert!(has_unit || dimensionless.contains(&name.as_str()), "{}.{name}: no SI unit suffix", slot.name);
            }
        }
    }
}
