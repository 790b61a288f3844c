# Out-of-family targets (scripts/make_out_of_family.py): built unlike atap's procedural
# generator. Evaluation only: atap bench --objects data/out_of_family/objects.yaml
objects:
- name: ood_mug_square_handle
  category: mug
  mesh: ood_mug_square_handle.obj
  affordance_mesh: ood_mug_square_handle_affordance.obj
  collision_mesh: ood_mug_square_handle_collision.obj
  mass: 0.3
  rgba:
  - 0.85
  - 0.85
  - 0.8
  - 1.0
- name: ood_mug_d_handle_low
  category: mug
  mesh: ood_mug_d_handle_low.obj
  affordance_mesh: ood_mug_d_handle_low_affordance.obj
  collision_mesh: ood_mug_d_handle_low_collision.obj
  mass: 0.3
  rgba:
  - 0.3
  - 0.5
  - 0.8
  - 1.0
- name: ood_mug_tapered_high_handle
  category: mug
  mesh: ood_mug_tapered_high_handle.obj
  affordance_mesh: ood_mug_tapered_high_handle_affordance.obj
  collision_mesh: ood_mug_tapered_high_handle_collision.obj
  mass: 0.3
  rgba:
  - 0.8
  - 0.4
  - 0.3
  - 1.0
- name: ood_mug_wide_small_handle
  category: mug
  mesh: ood_mug_wide_small_handle.obj
  affordance_mesh: ood_mug_wide_small_handle_affordance.obj
  collision_mesh: ood_mug_wide_small_handle_collision.obj
  mass: 0.3
  rgba:
  - 0.4
  - 0.7
  - 0.4
  - 1.0
- name: ood_knife_finger_guard
  category: knife
  mesh: ood_knife_finger_guard.obj
  affordance_mesh: ood_knife_finger_guard_affordance.obj
  collision_mesh: ood_knife_finger_guard_collision.obj
  mass: 0.15
  rgba:
  - 0.2
  - 0.2
  - 0.2
  - 1.0
- name: ood_cleaver
  category: knife
  mesh: ood_cleaver.obj
  affordance_mesh: ood_cleaver_affordance.obj
  collision_mesh: ood_cleaver_collision.obj
  mass: 0.15
  rgba:
  - 0.45
  - 0.3
  - 0.2
  - 1.0
- name: ood_knife_round_handle
  category: knife
  mesh: ood_knife_round_handle.obj
  affordance_mesh: ood_knife_round_handle_affordance.obj
  collision_mesh: ood_knife_round_handle_collision.obj
  mass: 0.15
  rgba:
  - 0.7
  - 0.1
  - 0.1
  - 1.0
- name: ood_scissors_asymmetric
  category: scissors
  mesh: ood_scissors_asymmetric.obj
  affordance_mesh: ood_scissors_asymmetric_affordance.obj
  collision_mesh: ood_scissors_asymmetric_collision.obj
  mass: 0.08
  rgba:
  - 0.1
  - 0.3
  - 0.8
  - 1.0
- name: ood_scissors_large_loops
  category: scissors
  mesh: ood_scissors_large_loops.obj
  affordance_mesh: ood_scissors_large_loops_affordance.obj
  collision_mesh: ood_scissors_large_loops_collision.obj
  mass: 0.08
  rgba:
  - 0.9
  - 0.6
  - 0.1
  - 1.0
- name: ood_scissors_thick_rings
  category: scissors
  mesh: ood_scissors_thick_rings.obj
  affordance_mesh: ood_scissors_thick_rings_affordance.obj
  collision_mesh: ood_scissors_thick_rings_collision.obj
  mass: 0.08
  rgba:
  - 0.2
  - 0.6
  - 0.3
  - 1.0
