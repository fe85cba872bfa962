# template_alignment (take scope): object poses at the start of each take (docs/template_alignment.md).
# All keys and defaults: TemplateAlignmentStage::DefaultOptions (stages/template_alignment/template_alignment_stage.cpp)
# and TemplateAlignmentOptions (template_alignment.h); only the ones worth tuning are repeated here.
# Initial Kinect frames considered; per object those before its sensor moves are fused (robust per-pixel mean).
frames: 15
# Scene points below this height (world z, metres) are floor.
floor_distance_m: 0.008
# auto = manual pose > prior ICP > prerejective > SAC-IA; sac_ia | prerejective | icp force one method.
method: auto
# A pose is confident when fitness >= min_fitness and inlier RMSE <= max_inlier_rmse (metres).
min_fitness: 0.8
max_inlier_rmse: 0.003
# Prior gate: a result farther than this from the marker prior falls back to prior ICP, else the prior.
max_prior_deviation_m: 0.010
max_prior_deviation_deg: 9.0
# Scene points near the rig's hand sensors (<side>_hand_back, <side>_*_tip, <side>_forearm) are dropped.
remove_hands: true
# Objects standing on the floor as in their scan are aligned by a turn about the vertical and a shift along
# the floor only (height and tilt from the floor).
planar_resting: true
# Refine the take camera's marker pose with the floor seen in depth.
floor_refinement: true
# Resting objects thinner than colour_refinement_max_thickness_m: refine the turn about the vertical and the
# shift across the viewing ray against the silhouette in the first colour frame (on the samples it fixes the
# s02 t03 pen, 4.40 -> 0.76 mm offset, and moves the t01 pen 0.8 mm the wrong way; docs/template_alignment.md).
colour_refinement: true
colour_refinement_max_thickness_m: 0.02
