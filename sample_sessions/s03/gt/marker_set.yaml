# TRUE actor of this session (closecap-synth actor.morphology, seed 103): the nominal file with every bone scaled and the sensor placements perturbed.
# nominal: ../marker_sets/intricate_two_hand.yaml
name: intricate_two_hand
skeleton: adult
sensors:
  - station: 1
    name: right_thumb_tip
    segment: RightHandThumb3
    segment_from_sensor: {translation: [-0.0141375967, 0.00911813204, 0.000472872493], rotation: [-0.000274571773, 0.0012121388, 0.707867744, 0.706343906]}
  - station: 2
    name: right_index_tip
    segment: RightHandIndex3
    segment_from_sensor: {translation: [-0.00913745198, 0.00993982475, -0.00169783649], rotation: [-0.0225429076, 0.00255556717, 0.710762784, 0.703065823]}
  - station: 3
    name: right_middle_tip
    segment: RightHandMiddle3
    segment_from_sensor: {translation: [-0.0129530062, 0.00728786826, 0.000397306066], rotation: [-0.0124684813, -0.0351286798, 0.71461487, 0.698524231]}
  - station: 4
    name: right_ring_tip
    segment: RightHandRing3
    segment_from_sensor: {translation: [-0.0105162603, 0.0114460452, -0.00113166021], rotation: [0.00185719781, 0.0406516449, 0.698006087, 0.714934611]}
  - station: 5
    name: right_pinky_tip
    segment: RightHandPinky3
    segment_from_sensor: {translation: [-0.0123938115, 0.00788782141, -7.07750515e-05], rotation: [0.0289180413, -0.0248820879, 0.701355648, 0.711789915]}
  - station: 6
    name: right_hand_back
    segment: RightHand
    segment_from_sensor: {translation: [-0.0488167927, 0.023730385, -0.000767846961], rotation: [-0.0119559274, -0.0133174933, 0.713623133, 0.700301167]}
  - station: 7
    name: left_thumb_tip
    segment: LeftHandThumb3
    segment_from_sensor: {translation: [0.01266515, 0.0103074102, 0.00033484449], rotation: [0.707652023, -0.706552064, 0.0027599842, -0.00227540442]}
  - station: 8
    name: left_index_tip
    segment: LeftHandIndex3
    segment_from_sensor: {translation: [0.00868515282, 0.00822097572, -0.000112685071], rotation: [0.718831592, -0.694814827, 0.0209040384, 0.00874756391]}
  - station: 9
    name: left_middle_tip
    segment: LeftHandMiddle3
    segment_from_sensor: {translation: [0.0129069797, 0.00650525209, 0.000468255765], rotation: [0.711490859, -0.702082429, 0.024416472, 0.0162743683]}
  - station: 10
    name: left_ring_tip
    segment: LeftHandRing3
    segment_from_sensor: {translation: [0.0111080696, 0.00981103626, 0.00190884673], rotation: [0.697883403, -0.716137868, 0.0102589281, 0.000250865129]}
  - station: 11
    name: left_pinky_tip
    segment: LeftHandPinky3
    segment_from_sensor: {translation: [0.0109698731, 0.00729363529, 0.0017314977], rotation: [0.725826038, -0.687393471, 0.0132400799, 0.0221693238]}
  - station: 12
    name: left_hand_back
    segment: LeftHand
    segment_from_sensor: {translation: [0.0487765182, 0.0229860383, 6.52848773e-05], rotation: [0.696226877, -0.717208345, -0.00788218435, -0.028604139]}
