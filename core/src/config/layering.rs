//! TOML layering: how one config document is laid over another. Every layered config of the
//! project goes through [`layer`]: `RunConfig::from_layers` (defaults, `--config`, `--env`
//! fragments) and `EnvConfig::from_toml_files` (a world file plus a LiDAR spec file).

/// Lays `over` onto `base`, key by key:
///
/// - a table laid over a table merges recursively, so `[lidar] n_nearest = 3` changes only
///   `lidar.n_nearest` and keeps `lidar.max_range`;
/// - everything else replaces what was there: scalars, arrays (an array is never appended to or
///   merged element-wise: `obstacles = []` empties the list), a table over a non-table, and a
///   non-table over a table;
/// - **a tagged table whose `kind` changes is replaced whole**: when both tables carry a `kind`
///   key and the values differ (a `rect` boundary becoming a `circle`, a `unicycle` model
///   becoming `holonomic`, reward `paper001` becoming `paper000`), the new table is a different
///   enum variant, and merging would either leave the old variant's keys behind (rejected as
///   unknown by `deny_unknown_fields`) or silently carry a value over into a field of the same
///   name with a different meaning (`speed`, `collision_reward`). The new variant's missing
///   keys take their own defaults instead. When only one side has a `kind`, or both have the
///   same one, the tables merge as usual.
///
/// # History
/// There used to be two merges. `RunConfig::from_layers` had the `kind` rule above;
/// `EnvConfig::from_toml_files` merged tables unconditionally, so there a `kind` change kept
/// the old variant's keys: that failed on a leftover key, or (when every leftover key also
/// exists in the new variant) gave the new variant the old one's values. The `kind` rule is kept
/// for both because it is what `launcher` has always applied to `--env` files, and it is the
/// reading a config author means; for every pair of files under `configs/` the two merges agree
/// (the LiDAR spec files have no `kind`).
pub fn layer(base: &mut toml::Table, over: toml::Table) {
    for (key, value) in over {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) if !kind_changes(b, &o) => {
                layer(b, o)
            }
            (_, value) => {
                base.insert(key, value);
            }
        }
    }
}

/// True when both tables name a `kind` and the two differ.
fn kind_changes(a: &toml::Table, b: &toml::Table) -> bool {
    matches!((a.get("kind"), b.get("kind")), (Some(x), Some(y)) if x != y)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t(s: &str) -> toml::Table {
        toml::from_str(s).expect("test TOML")
    }

    fn layered(base: &str, over: &str) -> toml::Table {
        let mut b = t(base);
        layer(&mut b, t(over));
        b
    }

    #[test]
    fn tables_merge_recursively() {
        let r = layered(
            "[lidar]\nmax_range = 5.0\nn_nearest = 2\n[run]\nseed = 1\n",
            "[lidar]\nn_nearest = 3\n",
        );
        assert_eq!(
            r,
            t("[lidar]\nmax_range = 5.0\nn_nearest = 3\n[run]\nseed = 1\n")
        );
        let r = layered("[a.b]\nx = 1\ny = 2\n", "[a.b]\ny = 3\n[a.c]\nz = 4\n");
        assert_eq!(r, t("[a.b]\nx = 1\ny = 3\n[a.c]\nz = 4\n"));
    }

    #[test]
    fn scalars_and_arrays_are_replaced() {
        let r = layered("x = 1\nv = [1, 2, 3]\n", "x = \"s\"\nv = [9]\n");
        assert_eq!(r, t("x = \"s\"\nv = [9]\n"));
        let r = layered("[w]\nobstacles = [{ x = 1 }]\n", "[w]\nobstacles = []\n");
        assert_eq!(r, t("[w]\nobstacles = []\n"));
    }

    #[test]
    fn a_table_and_a_non_table_replace_each_other() {
        assert_eq!(layered("a = 1\n", "[a]\nx = 2\n"), t("[a]\nx = 2\n"));
        assert_eq!(layered("[a]\nx = 2\n", "a = 1\n"), t("a = 1\n"));
    }

    #[test]
    fn a_changed_kind_replaces_the_table_whole() {
        let r = layered(
            "[b]\nkind = \"rect\"\nwidth = 7.0\nheight = 7.0\n",
            "[b]\nkind = \"circle\"\nradius = 3.0\n",
        );
        assert_eq!(r, t("[b]\nkind = \"circle\"\nradius = 3.0\n"));
    }

    #[test]
    fn the_same_or_a_one_sided_kind_merges() {
        let r = layered(
            "[b]\nkind = \"rect\"\nwidth = 7.0\n",
            "[b]\nkind = \"rect\"\nheight = 5.0\n",
        );
        assert_eq!(r, t("[b]\nkind = \"rect\"\nwidth = 7.0\nheight = 5.0\n"));
        let r = layered("[b]\nkind = \"rect\"\nwidth = 7.0\n", "[b]\nheight = 5.0\n");
        assert_eq!(r, t("[b]\nkind = \"rect\"\nwidth = 7.0\nheight = 5.0\n"));
        let r = layered("[b]\nwidth = 7.0\n", "[b]\nkind = \"rect\"\n");
        assert_eq!(r, t("[b]\nwidth = 7.0\nkind = \"rect\"\n"));
    }

    #[test]
    fn keys_only_in_base_survive_and_new_keys_are_added() {
        let r = layered("a = 1\n", "b = 2\n");
        assert_eq!(r, t("a = 1\nb = 2\n"));
    }
}
