# The hand-maintained part of docs/results/README.md: for every directory under docs/results/ (archive/
# excepted), what the study was for and whether it still describes the code. Prose only: every figure,
# seed, commit, date and command in the index is derived from the directory's own files by
# scripts/update_results_index.py, which also fails when a directory has no entry here or an entry names
# no directory (tests/test_results_index.py runs it).
#
#   name: {purpose: "<one sentence>", status: current | superseded, superseded_by: <dir or null>,
#          headline: "<variant label as atap report names it>" (optional: the row group the headline shows)}
#
# current: the dev study of the realistic world (issue 32) and the test-split studies of the latest
# freeze cited in the README (`085c86c`, the test5 freeze); everything older is superseded.
# superseded_by names the study that took over the question (null: nothing did, a one-off diagnostic).
# Order: current first, then superseded, newest first; the index keeps this order.

# --- current
backends_dev: {purpose: "Issue 37's cross-backend table: gt-grasp, atap and recon-nbv on dev 0-29 of the three tasks in PyBullet (rows of backends_dev_v1, fbf8371) and in ManiSkill3 after its physics fixes (grasp action, rest offset, history-free steps) on the same scenes; backends_timing gives the time ratio (README.md there).", status: superseded, superseded_by: backends_hand, headline: "atap [world.backend=maniskill3]"}
backends_squeeze: {purpose: "ManiSkill3 with only the Franka Hand's grasp action (1c317a5) beside the PyBullet rows: atap up, gt-grasp down on scissors from the physics history; the measurement that led to the rest offset and history-free steps (README.md there).", status: superseded, superseded_by: backends_dev}
backends_dev_v1: {purpose: "Issue 37's first cross-backend table (PyBullet fbf8371, ManiSkill3 d3c3c54, before the backend's physics fixes); rows gzipped (README.md there).", status: superseded, superseded_by: backends_dev, headline: "atap [world.backend=maniskill3]"}
backends_timing: {purpose: "The per-episode time of atap in PyBullet and in ManiSkill3, side by side in one benchmarks/bench_episode.py run at bc1c6f7 (dev 0-2 of each task): issue 37's time ratio (README.md there).", status: superseded, superseded_by: backends_timing_hand}
backends_bridge: {purpose: "atap on dev 0-29 in both backends at f74ee78 (the hidden-gap bridge): ManiSkill3 rows run there, PyBullet rows from dev_bridge_0_99; no episode changed against backends_gap10 (README.md there).", status: superseded, superseded_by: backends_hand}
backends_gap10: {purpose: "atap on dev 0-29 in both backends after the 10 cm merge gap (ManiSkill3 rows at bfd88af, PyBullet rows from dev_gap10_0_99): the issue-37 gap at that code (README.md there).", status: superseded, superseded_by: backends_bridge}
backends_cross: {purpose: "Each backend's atap grasps of backends_dev executed in both backends from the same state (benchmarks/bench_backend_cross.py): the planned x executed FGS table that tells a perception gap from an execution gap (README.md there).", status: current, superseded_by: null}
dev_gap10_0_99: {purpose: "atap on the realistic default world, dev 0-99, at adc78ea (segmenter.merge_gap 10 cm); compared with dev_height_0_99 on the same scenes: mug 6 and knife 83 get their first masks, knife 83 now succeeds, no other outcome moves (README.md there).", status: superseded, superseded_by: dev_bridge_0_99}
dev_height_0_99: {purpose: "atap on the realistic default world (dev 0-99) and at noise 2 (0-29) at c55830c, after the pedestal height bound: the episode-level check of docs/results/localisation_pedestal_height (README.md there); gt-grasp and the idealized world stay in dev_ghost_0_99.", status: superseded, superseded_by: dev_gap10_0_99, headline: "atap [world.noise_scale=1.0]"}
localisation_pedestal_height: {purpose: "First-frame target localisation after the pedestal height bound (segmenter.pedestal_height_ratio = 1): bench_localisation outputs on dev 0-99 with their commands (README.md there); scissors seed 15 placed, no other seed moved.", status: current, superseded_by: null}
speed_workers: {purpose: "Throughput of 1 and 2 local workers on the same 60 dev episodes (atap and recon-nbv, seeds 0-9 of each task) after workers inherit THREAD_ENV when they spawn: what benchmarks/bench_workers.py printed (docs/speed.md names the command).", status: current, superseded_by: null}
dev_bridge_0_99: {purpose: "Issue 32's targets on its own seeds (dev 0-99) after the hidden-gap bridge and the colour-matched fragments (f74ee78): atap on the realistic default world, noise 2, the idealized world and gt-grasp, every run at that commit (README.md there); all 8 measured targets met.", status: current, superseded_by: null, headline: "atap [mask_provider=geometric, world.noise_scale=1.0, world.sensor=l515]"}
dev_ghost_0_99: {purpose: "Issue 32's targets on its own seeds (dev 0-99) after the ghost test in sensor units and the 6 cm merge gap (8b98a48): atap on the realistic default world, noise 2, the idealized world and gt-grasp (README.md there lists each run's commit).", status: superseded, superseded_by: dev_bridge_0_99, headline: "atap [mask_provider=geometric, segmenter.merge_gap=0.06, world.noise_scale=1.0, world.sensor=l515]"}
localisation_bridge: {purpose: "First-frame target localisation after the hidden-gap bridge and the colour-matched fragments of the fitted model (bench_localisation.py, dev 0-99), scissors before and after with per-seed IoUs: the printed outputs with their commands (README.md there).", status: current, superseded_by: null}
localisation_merge_gap10: {purpose: "First-frame target localisation with segmenter.merge_gap 6 cm, 10 cm (the default since adc78ea) and 15 cm (bench_localisation.py, dev 0-99): the printed outputs with their commands (README.md there).", status: current, superseded_by: null}
localisation_merge_gap: {purpose: "First-frame target localisation with segmenter.merge_gap 3 cm and 6 cm (bench_localisation.py, dev 0-99): the printed outputs with their commands (README.md there).", status: superseded, superseded_by: localisation_merge_gap10}
dev_ghost_timing: {purpose: "The controlled time ratio of issue 32 at 8b98a48: atap on the realistic default and on the idealized world, back to back on an idle machine, dev 0-9 (its sensing_targets.md gives the ratio).", status: current, superseded_by: null, headline: "atap [mask_provider=geometric, world.sensor=l515]"}
dev_pedestal: {purpose: "atap on the realistic default world after the first frame's pedestal rescoring (a2a5e63), dev seeds 0-59: paired with dev_fit's rows on the same 180 scenes.", status: current, superseded_by: null}
localisation_pedestal: {purpose: "First-frame target localisation with the segmenter's pedestal rescoring (bench_localisation.py, dev 0-29), against localisation_fit's fit_600_4 on the same scenes; the printed outputs with their commands (README.md there).", status: current, superseded_by: null}
view_space_world: {purpose: "v_aff (issue 33) of today's default world and of the opt-in bin layout on dev seeds 0-29 (atap scene stats outputs with their commands, README.md there): the world has no hard scenes yet.", status: current, superseded_by: null}
speed_veil: {purpose: "The veil test (perception.depth_filter.veil_pixels) on per-component planes instead of (H, W, 3) stacks and np.cross, against 2648a72 in one run (benchmarks/bench_episode.py --from docs/results/speed_veil prints it): the same outcomes in all 9 episodes, the cloud stage 0.79x.", status: current, superseded_by: null}
speed_v2: {purpose: "The speed profile after the target scorer's fit bounds (benchmarks/bench_episode.py --from docs/results/speed_v2 prints it): atap at 3943b67 against 0af6d3b's code on dev seeds 0-2 of the default world, on an idle machine.", status: current, superseded_by: null}
dev_fit: {purpose: "atap on the realistic default world after the target scorer's fit bounds (0af6d3b), dev seeds 0-59: the same scenes as dev_sensing_v2's default-world atap rows, for the paired check that the faster target choice keeps FGS.", status: current, superseded_by: null}
localisation_fit: {purpose: "The target scorer's fit bounds (600 points, 4 ICP starts against 2000 / 8) chosen on dev by bench_localisation.py: the same first-mask IoU >= 0.5 share, less time; the printed outputs with their commands (README.md there).", status: current, superseded_by: null}
speed_v1: {purpose: "The speed profile of issue 36 (benchmarks/bench_episode.py --from docs/results/speed_v1 prints it): atap per-stage medians at 98be9bc and after the exact speed-ups, on dev seeds 0-2 of both worlds, on an idle machine; same outcomes in all 18 episodes.", status: current, superseded_by: null}
dev_sensing_v2: {purpose: "Dev study of the realistic default world with reproducible perception-only segmentation (numpy RANSAC): atap beside recon-nbv, gt-grasp, the idealized world and noise 2; the headline is the default world. The gt-grasp and idealized-world rows, and their run lines, are copied from dev_sensing (neither uses the segmenter; the code since gives the same rows).", status: current, superseded_by: null, headline: "atap [mask_provider=geometric, world.noise_scale=1.0, world.sensor=l515]"}
dev_sensing: {purpose: "Dev study of the realistic world (issue 32): atap on the L515 model with perception-only masks at several noise scales, beside the idealized world and gt-grasp; the headline is the default world. Its segmentation used Open3D RANSAC, which is not reproducible between runs.", status: superseded, superseded_by: dev_sensing_v2, headline: "atap [mask_provider=geometric, world.noise_scale=1.0, world.sensor=l515]"}
test_v8_pooled3: {purpose: "The test5 freeze pooled over test5, test6 and test7 for atap, recon-nbv and gt-grasp: the main comparison.", status: current, superseded_by: null}
test_v8c: {purpose: "The test5 freeze on split test7, atap against recon-nbv (with gt-grasp) only, to tighten the main comparison.", status: current, superseded_by: null}
test_v8b: {purpose: "The test5 freeze (every method) on split test6, held-out scenes no earlier run used.", status: current, superseded_by: null}
test_v8: {purpose: "The test5 freeze (grasp-aware stop with quality bar 0.88, checkers at the executed opening) on split test5: the README's test table.", status: current, superseded_by: null}
out_of_family_v8: {purpose: "Every method at the test5 freeze on the out-of-family objects: does the frozen method transfer.", status: current, superseded_by: null}

# --- superseded (newest first)
backends_physx60: {purpose: "A probe of ManiSkill3 at 60 PhysX solver iterations (PyBullet's world.solver_iterations) instead of ManiSkill3's 15: atap a little higher, gt-grasp lower on scissors, execution 4x slower; not adopted (README.md there).", status: superseded, superseded_by: backends_dev, headline: "atap [world.backend=maniskill3]"}
dev_sensing_timing: {purpose: "The controlled time ratio of issue 32: atap on the realistic default and on the idealized world, back to back on an idle machine (its sensing_targets.md gives the ratio; its FGS figures are a subset of dev_sensing's).", status: superseded, superseded_by: dev_ghost_timing, headline: "atap [mask_provider=geometric, world.sensor=l515]"}
dev_rail_0_99: {purpose: "Issue 32's targets on its own seeds (dev 0-99): atap on the realistic default world after the long-rail pedestal (c4a32ce), gt-grasp and the idealized world; its time ratio is not controlled (README.md there).", status: superseded, superseded_by: dev_ghost_0_99, headline: "atap [mask_provider=geometric, world.noise_scale=1.0, world.sensor=l515]"}
test_v8_pooled: {purpose: "The test5 freeze pooled over test5 and test6 (every method); its atap vs recon-nbv reading is superseded by the three-split pool, its other methods' pooled figures are only here.", status: superseded, superseded_by: test_v8_pooled3}
dev_gaq88_fom02: {purpose: "Both test5 candidates together (quality bar 0.88 and open margin 0.02) on the dev scenes: the frozen atap episodes of the test5 freeze on dev.", status: superseded, superseded_by: dev_sensing}
dev_gaq88_recon: {purpose: "The quality-bar rows of dev_gaq88 beside recon-nbv on the same dev scenes (steps ratio and FGS difference).", status: superseded, superseded_by: null}
dev_gaq88: {purpose: "A quality bar on the grasp-aware stop (grasp_aware_min_quality=0.88) on the dev scenes against the e32d263 freeze.", status: superseded, superseded_by: dev_gaq88_fom02}
dev_fom02_wm06: {purpose: "Checkers at the executed opening plus a narrower grasp width margin on the dev scenes (not adopted).", status: superseded, superseded_by: null}
dev_clamp_tm2: {purpose: "Table-depth clamp of grasp poses with a 2 mm margin on the dev scenes (not adopted).", status: superseded, superseded_by: null}
dev_obs_60_99: {purpose: "atap-observed-grasp (no imagined surface in the grasp) on dev against the frozen atap rows.", status: superseded, superseded_by: null}
dev_fom02: {purpose: "Both checkers at the opening the execution uses (feasibility_open_margin=0.02) on dev; adopted at the test5 freeze.", status: superseded, superseded_by: dev_gaq88_fom02}
dev_logreg: {purpose: "A grasp score learned from executions (logistic regression, dev_top6_logreg) in the closed loop on dev (not adopted).", status: superseded, superseded_by: null}
dev_gatop1: {purpose: "Grasp-aware stop on the first-ranked grasp's contacts only (grasp_aware_top=1) on dev (not adopted).", status: superseded, superseded_by: null}
dev_ovl20: {purpose: "The overlap term q_overlap at weight 0.2 in the single-view grasp score on the dev scenes (not adopted).", status: superseded, superseded_by: null}
dev_sup35: {purpose: "support_points_ref=35 for the single-view support term on dev, aimed at scissors slips (not adopted).", status: superseded, superseded_by: null}
dev_atap_recon_0_99: {purpose: "atap at the e32d263 freeze beside recon-nbv on the dev scenes.", status: superseded, superseded_by: dev_gaq88_recon}
dev_atap_0_99: {purpose: "The dev table beside the e32d263 freeze: atap (its episodes) on the dev scenes.", status: superseded, superseded_by: dev_gaq88_fom02}
test_v7_pooled: {purpose: "The e32d263 freeze pooled over test3 and test4.", status: superseded, superseded_by: test_v8_pooled}
test_v7b: {purpose: "The e32d263 freeze on split test4, held-out scenes no earlier run used.", status: superseded, superseded_by: test_v8b}
test_v7: {purpose: "The e32d263 freeze (grasp-aware verification on in atap) on split test3.", status: superseded, superseded_by: test_v8}
out_of_family_v7: {purpose: "The three methods e32d263 changed (grasp-aware verification on) on the out-of-family objects.", status: superseded, superseded_by: out_of_family_v8}
dev_gt_0_99: {purpose: "The world's ceiling on dev: gt-grasp on the dev scenes of the idealized world.", status: superseded, superseded_by: dev_sensing}
dev_depth_pos: {purpose: "Dropping the single-view generator's shortest grasp depth against knife slips on dev (not adopted).", status: superseded, superseded_by: null}
dev_ga_30_59: {purpose: "Grasp-aware verification (then atap-grasp-aware) against atap on new dev seeds; it was turned on for the e32d263 freeze.", status: superseded, superseded_by: test_v7}
out_of_family_v6: {purpose: "Four methods at 2fba1dc (stop rule leaving out depth-contradicted points) on the out-of-family objects.", status: superseded, superseded_by: out_of_family_v7}
test_v6: {purpose: "The sixth test table: stop rule of 2fba1dc (r_t leaves out the points the depth contradicts).", status: superseded, superseded_by: test_v7}
dev_consistent2: {purpose: "The 2fba1dc stop rule and grasp-aware verification on top of it on dev.", status: superseded, superseded_by: test_v6}
verification_gain: {purpose: "Diagnostic of what each view change verified of the affordance (reachable vs consistent r_t scope) on dev.", status: superseded, superseded_by: null}
out_of_family_v5: {purpose: "Four methods with the grasp stage of the fifth test table (1b938a1) on the out-of-family objects.", status: superseded, superseded_by: out_of_family_v6}
test_v5: {purpose: "The fifth test table: q_H sees contact faces (grasp stage of f1c093d, frozen at 1b938a1).", status: superseded, superseded_by: test_v6}
dev_sup40: {purpose: "support_points_ref=40 for the single-view support term on dev (not adopted).", status: superseded, superseded_by: null}
dev_qhanti_20: {purpose: "q_H with the contact-face term (f1c093d) on further dev seeds for atap, atap-observed-grasp and recon-nbv.", status: superseded, superseded_by: test_v5}
dev_qhanti: {purpose: "q_H with the contact-face term (f1c093d) on dev.", status: superseded, superseded_by: test_v5}
dev_qh0: {purpose: "atap without the hypotheses' grasp quality (hypothesis_grasp_weight=0) on dev.", status: superseded, superseded_by: dev_qhanti}
test_v4: {purpose: "The fourth test table: q_antipodal and the URDF hand model (771ba6f).", status: superseded, superseded_by: test_v5}
dev_grasp_variants: {purpose: "atap-observed-grasp and atap-grasp-aware against atap and recon-nbv on further dev seeds at 771ba6f.", status: superseded, superseded_by: dev_qhanti}
dev_grasp_hand: {purpose: "Dev scenes with q_antipodal and the URDF hand model (177080f, the fourth table's grasp stage), plus two atap variants.", status: superseded, superseded_by: test_v4}
dev_grasp_antipodal: {purpose: "Dev scenes with the q_antipodal grasp score alone (8d35f29).", status: superseded, superseded_by: test_v4}
dev_grasp_before: {purpose: "Dev scenes before the fourth table's two grasp-stage changes (0e9bde7), with gt-grasp.", status: superseded, superseded_by: test_v4}
grasp_outcomes: {purpose: "Execution diagnostics: each scene's top-ranked grasps executed from one saved state, FGS per feature tercile, and the learned grasp score's fit.", status: superseded, superseded_by: null}
grasp_timing: {purpose: "Grasp-stage time unloaded at 0e9bde7 and before its speed-up (4212c70), with a check that no decision changed.", status: superseded, superseded_by: null}
dev_v3: {purpose: "gt-grasp on dev (knife, scissors) in the world of 4212c70: the world's ceiling with two trials per scene.", status: superseded, superseded_by: dev_gt_0_99}
test_v3: {purpose: "The third test table: world of 4212c70 (two trials per scene), grasp stage of 0e9bde7.", status: superseded, superseded_by: test_v4}
gt_repeatability: {purpose: "How often a GT or method grasp repeats when executed again from one saved state (bench_gt_repeatability.py outputs).", status: superseded, superseded_by: null}
test_v2: {purpose: "The second test table: world of 0671db5 (execution-verified solvability, one trial).", status: superseded, superseded_by: test_v3}
behaviour_check: {purpose: "Check that the architecture refactor after e5d8d31 changed no row (compare_results.py on dev).", status: superseded, superseded_by: null}
dev_main: {purpose: "First look at grasp-aware verification (atap-grasp-aware) on dev, run from main after the first test split.", status: superseded, superseded_by: dev_ga_30_59}
out_of_family_test: {purpose: "Every method at e5d8d31 on the out-of-family objects: the first transfer check.", status: superseded, superseded_by: out_of_family_v5}
test: {purpose: "The first test table: world of e5d8d31 (plan-only solvability), every method.", status: superseded, superseded_by: test_v2}
dev: {purpose: "The dev table beside the first test table (e5d8d31).", status: superseded, superseded_by: dev_atap_0_99}
dev15: {purpose: "Dev study of the previous session, before the arm model, batched IK and the semantic-nbv stop rule.", status: superseded, superseded_by: dev}
full: {purpose: "The first paper-scale study (antipodal grasp stage, GT feasibility, d741f62): every method then registered, on dev.", status: superseded, superseded_by: test}
backends_hand: {purpose: "gt-grasp, atap and recon-nbv on dev 0-29 in both backends, every run at a958436, each backend planning for its own hand (ATAPConfig.hand=auto: panda_v2 on ManiSkill3); the PyBullet atap rows are identical to backends_bridge's (README.md there).", status: current, superseded_by: null}
backends_timing_hand: {purpose: "Per-episode time of atap in both backends side by side (benchmarks/bench_episode.py, dev 0-2 of each task) at e2e96b4, each backend planning for its own hand: issue 37's time ratio (README.md there).", status: current, superseded_by: null}
