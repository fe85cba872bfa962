# TRUE actor of this session (closecap-synth actor.morphology, seed 101): the nominal file with every bone scaled and the sensor placements perturbed.
# nominal: ../marker_sets/intricate_two_hand.yaml
name: intricate_two_hand
skeleton: adult
sensors:
  - station: 1
    name: right_thumb_tip
    segment: RightHandThumb3
    segment_from_sensor: {translation: [-0.0130062078, 0.00848639574, 0.000906822491], rotation: [0.00601278983, -0.00126284262, 0.702704225, 0.711455567]}
  - station: 2
    name: right_index_tip
    segment: RightHandIndex3
    segment_from_sensor: {translation: [-0.0133668333, 0.0101439828, -0.0014171965], rotation: [0.00555609688, -0.0108961571, 0.717504655, 0.696446318]}
  - station: 3
    name: right_middle_tip
    segment: RightHandMiddle3
    segment_from_sensor: {translation: [-0.0100879012, 0.00900878039, 0.00159821648], rotation: [0.00788577978, -0.0191286134, 0.729683739, 0.683471691]}
  - station: 4
    name: right_ring_tip
    segment: RightHandRing3
    segment_from_sensor: {translation: [-0.0131006879, 0.00985619264, 0.00172806856], rotation: [3.64709084e-06, 0.00351916207, 0.703067615, 0.711114298]}
  - station: 5
    name: right_pinky_tip
    segment: RightHandPinky3
    segment_from_sensor: {translation: [-0.00905325556, 0.011111787, -0.00103204652], rotation: [0.00310740297, 0.00940049801, 0.694498335, 0.719426186]}
  - station: 6
    name: right_hand_back
    segment: RightHand
    segment_from_sensor: {translation: [-0.0506936028, 0.0222576566, 0.000656236376], rotation: [-0.00434364284, 0.0109783001, 0.704124646, 0.709978234]}
  - station: 7
    name: left_thumb_tip
    segment: LeftHandThumb3
    segment_from_sensor: {translation: [0.0165725232, 0.00787227265, -0.00213866791], rotation: [0.693078788, -0.720714025, -0.00215405979, 0.014437748]}
  - station: 8
    name: left_index_tip
    segment: LeftHandIndex3
    segment_from_sensor: {translation: [0.00874798385, 0.00858534016, -0.000326782629], rotation: [0.703712213, -0.710401567, 0.00914939036, -0.00591798915]}
  - station: 9
    name: left_middle_tip
    segment: LeftHandMiddle3
    segment_from_sensor: {translation: [0.0112885201, 0.00941512046, -0.000136487345], rotation: [0.712754991, -0.701407791, 0.00237739919, -0.00133455073]}
  - station: 10
    name: left_ring_tip
    segment: LeftHandRing3
    segment_from_sensor: {translation: [0.012756963, 0.00865200635, -0.000237221309], rotation: [0.726238029, -0.686929976, 0.0165695344, 0.0207601326]}
  - station: 11
    name: left_pinky_tip
    segment: LeftHandPinky3
    segment_from_sensor: {translation: [0.0109753786, 0.0100727109, 0.00183780162], rotation: [0.698413606, -0.714548443, 0.0404049146, -0.00252987514]}
  - station: 12
    name: left_hand_back
    segment: LeftHand
    segment_from_sensor: {translation: [0.0503124832, 0.0252836426, -0.00152013112], rotation: [0.706270235, -0.706954323, -0.0313447682, -0.020382504]}
