# Out-of-family targets (scripts/make_out_of_family.py): built unlike atap's procedural
# generator. Development set (tune on it): atap bench --objects data/out_of_family_dev/objects.yaml
objects:
- name: dev_mug_oval_handle
  category: mug
  mesh: dev_mug_oval_handle.obj
  affordance_mesh: dev_mug_oval_handle_affordance.obj
  collision_mesh: dev_mug_oval_handle_collision.obj
  mass: 0.3
  rgba:
  - 0.9
  - 0.9
  - 0.9
  - 1.0
- name: dev_mug_tall_c_handle
  category: mug
  mesh: dev_mug_tall_c_handle.obj
  affordance_mesh: dev_mug_tall_c_handle_affordance.obj
  collision_mesh: dev_mug_tall_c_handle_collision.obj
  mass: 0.3
  rgba:
  - 0.5
  - 0.2
  - 0.6
  - 1.0
- name: dev_mug_trapezoid_handle
  category: mug
  mesh: dev_mug_trapezoid_handle.obj
  affordance_mesh: dev_mug_trapezoid_handle_affordance.obj
  collision_mesh: dev_mug_trapezoid_handle_collision.obj
  mass: 0.3
  rgba:
  - 0.9
  - 0.7
  - 0.2
  - 1.0
- name: dev_knife_flat_wide_handle
  category: knife
  mesh: dev_knife_flat_wide_handle.obj
  affordance_mesh: dev_knife_flat_wide_handle_affordance.obj
  collision_mesh: dev_knife_flat_wide_handle_collision.obj
  mass: 0.15
  rgba:
  - 0.1
  - 0.1
  - 0.3
  - 1.0
- name: dev_knife_tapered_handle
  category: knife
  mesh: dev_knife_tapered_handle.obj
  affordance_mesh: dev_knife_tapered_handle_affordance.obj
  collision_mesh: dev_knife_tapered_handle_collision.obj
  mass: 0.15
  rgba:
  - 0.3
  - 0.5
  - 0.2
  - 1.0
- name: dev_knife_octagonal_handle
  category: knife
  mesh: dev_knife_octagonal_handle.obj
  affordance_mesh: dev_knife_octagonal_handle_affordance.obj
  collision_mesh: dev_knife_octagonal_handle_collision.obj
  mass: 0.15
  rgba:
  - 0.6
  - 0.4
  - 0.1
  - 1.0
- name: dev_scissors_long_ovals
  category: scissors
  mesh: dev_scissors_long_ovals.obj
  affordance_mesh: dev_scissors_long_ovals_affordance.obj
  collision_mesh: dev_scissors_long_ovals_collision.obj
  mass: 0.08
  rgba:
  - 0.8
  - 0.1
  - 0.5
  - 1.0
- name: dev_scissors_small_thin
  category: scissors
  mesh: dev_scissors_small_thin.obj
  affordance_mesh: dev_scissors_small_thin_affordance.obj
  collision_mesh: dev_scissors_small_thin_collision.obj
  mass: 0.08
  rgba:
  - 0.2
  - 0.2
  - 0.2
  - 1.0
- name: dev_scissors_one_big_loop
  category: scissors
  mesh: dev_scissors_one_big_loop.obj
  affordance_mesh: dev_scissors_one_big_loop_affordance.obj
  collision_mesh: dev_scissors_one_big_loop_collision.obj
  mass: 0.08
  rgba:
  - 0.1
  - 0.6
  - 0.7
  - 1.0
