# TRUE actor of this session (closecap-synth actor.morphology, seed 202): the nominal file with every bone scaled and the sensor placements perturbed.
# nominal: ../marker_sets/full_body.yaml
name: full_body
skeleton: adult
sensors:
  - station: 1
    name: right_thumb_tip
    segment: RightHandThumb3
    segment_from_sensor: {translation: [-0.0158610616, 0.00976236368, 0.00106583898], rotation: [0.00456525032, 0.00102598501, 0.714002276, 0.700127742]}
  - station: 2
    name: right_index_tip
    segment: RightHandIndex3
    segment_from_sensor: {translation: [-0.0113632763, 0.00823317185, -9.95734013e-05], rotation: [0.0054390504, -0.0270260148, 0.70760308, 0.706072158]}
  - station: 3
    name: right_middle_tip
    segment: RightHandMiddle3
    segment_from_sensor: {translation: [-0.00997791993, 0.00854967337, 0.00102974354], rotation: [-0.015774209, 0.0214286103, 0.701679291, 0.7119959]}
  - station: 4
    name: right_ring_tip
    segment: RightHandRing3
    segment_from_sensor: {translation: [-0.0111996636, 0.00798110359, -0.0027749802], rotation: [-0.00233289097, 0.00135234166, 0.706931598, 0.707276781]}
  - station: 5
    name: right_pinky_tip
    segment: RightHandPinky3
    segment_from_sensor: {translation: [-0.00942829554, 0.00650848564, -0.00118407924], rotation: [-0.0294603225, -0.0136996034, 0.707541567, 0.705924459]}
  - station: 6
    name: right_hand_back
    segment: RightHand
    segment_from_sensor: {translation: [-0.0481530783, 0.0227408867, -0.000626103955], rotation: [0.025166362, -0.0202977213, 0.691618734, 0.721538761]}
  - station: 7
    name: head
    segment: Head
    segment_from_sensor: {translation: [0.00181624162, 0.119390811, -0.0594647723], rotation: [0.30842827, -0.951208825, 0.00657525225, -0.00552633169]}
  - station: 8
    name: torso
    segment: Spine1
    segment_from_sensor: {translation: [0.000231667199, 0.118635783, 0.11261843], rotation: [0.999306197, 0.026156102, 0.0218664466, -0.0149946896]}
  - station: 9
    name: left_forearm
    segment: LeftForeArm
    segment_from_sensor: {translation: [0.180624351, 0.0365270037, 0.00187809635], rotation: [0.715713334, -0.697689986, 0.00509054673, -0.0309385334]}
  - station: 10
    name: left_hand_back
    segment: LeftHand
    segment_from_sensor: {translation: [0.0509062618, 0.0252961919, 0.00234931674], rotation: [0.683470694, -0.729616799, -0.0121801647, -0.0194623003]}
  - station: 11
    name: left_foot
    segment: LeftFoot
    segment_from_sensor: {translation: [0.000807000679, -0.0319328151, 0.0715170173], rotation: [0.50056592, -0.495175976, -0.520379722, -0.483155728]}
  - station: 12
    name: right_foot
    segment: RightFoot
    segment_from_sensor: {translation: [0.000390416561, -0.0311893689, 0.0680989343], rotation: [0.501587177, -0.502002643, -0.501282159, -0.495095796]}
