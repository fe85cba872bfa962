# TRUE actor of this session (closecap-synth actor.morphology, seed 202): the nominal file with every bone scaled and the sensor placements perturbed.
# nominal: ../skeletons/adult.yaml
name: adult
units: {length: m, angle: deg}
joints:
  - name: Hips
    parent: ~
    offset: [0, 0, 0]
    rotation_order: ZXY
    limits: {x: [-30, 30], y: [-45, 45], z: [-20, 20]}
  - name: Spine
    parent: Hips
    offset: [0, 0.0933690834, 0]
    rotation_order: ZXY
    limits: {x: [-30, 60], y: [-40, 40], z: [-30, 30]}
  - name: Spine1
    parent: Spine
    offset: [0, 0.161984895, 0]
    rotation_order: ZXY
    limits: {x: [-20, 40], y: [-30, 30], z: [-20, 20]}
  - name: Neck
    parent: Spine1
    offset: [0, 0.232403643, 0]
    rotation_order: ZXY
    limits: {x: [-40, 60], y: [-70, 70], z: [-40, 40]}
  - name: Head
    parent: Neck
    offset: [0, 0.0947930009, 0.00947930009]
    rotation_order: ZXY
    limits: {x: [-30, 40], y: [-40, 40], z: [-20, 20]}
  - name: LeftShoulder
    parent: Spine1
    offset: [0.0319037, 0.170153067, 0.0106345667]
    rotation_order: YZX
    limits: {x: [0, 0], y: [-20, 15], z: [-10, 25]}
  - name: LeftArm
    parent: LeftShoulder
    offset: [0.161007457, 0, 0]
    rotation_order: YZX
    limits: {x: [-80, 90], y: [-130, 40], z: [-95, 90]}
  - name: LeftForeArm
    parent: LeftArm
    offset: [0.262883903, 0, 0]
    rotation_order: YXZ
    limits: {x: [-85, 85], y: [-145, 0], z: [0, 0]}
  - name: LeftHand
    parent: LeftForeArm
    offset: [0.233997251, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [-20, 30], z: [-80, 70]}
  - name: LeftHandThumb1
    parent: LeftHand
    offset: [0.023358505, -0.0127410027, 0.023358505]
    rotation_order: ZYX
    limits: {x: [-20, 30], y: [-30, 30], z: [-50, 20]}
    orient: [0.960931359, 0.119578045, -0.243905091, 0.0531255199]
  - name: LeftHandThumb2
    parent: LeftHandThumb1
    offset: [0.0487239829, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [-10, 10], z: [-60, 10]}
  - name: LeftHandThumb3
    parent: LeftHandThumb2
    offset: [0.0298966965, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [-80, 15]}
  - name: LeftHandIndex1
    parent: LeftHand
    offset: [0.0972034036, 0, 0.023760832]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [-15, 20], z: [-90, 20]}
  - name: LeftHandIndex2
    parent: LeftHandIndex1
    offset: [0.0368205845, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [-110, 0]}
  - name: LeftHandIndex3
    parent: LeftHandIndex2
    offset: [0.0216600167, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [-80, 0]}
  - name: LeftHandMiddle1
    parent: LeftHand
    offset: [0.0989136418, 0, 0.00212717509]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [-15, 15], z: [-90, 20]}
  - name: LeftHandMiddle2
    parent: LeftHandMiddle1
    offset: [0.047435052, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [-110, 0]}
  - name: LeftHandMiddle3
    parent: LeftHandMiddle2
    offset: [0.0249900898, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [-80, 0]}
  - name: LeftHandRing1
    parent: LeftHand
    offset: [0.0966873689, -0.0010987201, -0.0186782417]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [-20, 15], z: [-90, 20]}
  - name: LeftHandRing2
    parent: LeftHandRing1
    offset: [0.0443574214, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [-110, 0]}
  - name: LeftHandRing3
    parent: LeftHandRing2
    offset: [0.0241124367, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [-80, 0]}
  - name: LeftHandPinky1
    parent: LeftHand
    offset: [0.074631793, -0.00373158965, -0.031718512]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [-30, 15], z: [-90, 20]}
  - name: LeftHandPinky2
    parent: LeftHandPinky1
    offset: [0.0309870634, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [-110, 0]}
  - name: LeftHandPinky3
    parent: LeftHandPinky2
    offset: [0.0202480633, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [-80, 0]}
  - name: RightShoulder
    parent: Spine1
    offset: [-0.0316618012, 0.16886294, 0.0105539337]
    rotation_order: YZX
    limits: {x: [0, 0], y: [-15, 20], z: [-25, 10]}
  - name: RightArm
    parent: RightShoulder
    offset: [-0.160831829, 0, 0]
    rotation_order: YZX
    limits: {x: [-80, 90], y: [-40, 130], z: [-90, 95]}
  - name: RightForeArm
    parent: RightArm
    offset: [-0.254161375, 0, 0]
    rotation_order: YXZ
    limits: {x: [-85, 85], y: [0, 145], z: [0, 0]}
  - name: RightHand
    parent: RightForeArm
    offset: [-0.265184964, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [-30, 20], z: [-70, 80]}
  - name: RightHandThumb1
    parent: RightHand
    offset: [-0.0201425398, -0.0109868399, 0.0201425398]
    rotation_order: ZYX
    limits: {x: [-20, 30], y: [-30, 30], z: [-20, 50]}
    orient: [0.960931359, 0.119578045, 0.243905091, -0.0531255199]
  - name: RightHandThumb2
    parent: RightHandThumb1
    offset: [-0.0486475373, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [-10, 10], z: [-10, 60]}
  - name: RightHandThumb3
    parent: RightHandThumb2
    offset: [-0.0301791074, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [-15, 80]}
  - name: RightHandIndex1
    parent: RightHand
    offset: [-0.0973945583, 0, 0.0238075587]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [-20, 15], z: [-20, 90]}
  - name: RightHandIndex2
    parent: RightHandIndex1
    offset: [-0.0373836269, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [0, 110]}
  - name: RightHandIndex3
    parent: RightHandIndex2
    offset: [-0.0252216878, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [0, 80]}
  - name: RightHandMiddle1
    parent: RightHand
    offset: [-0.0983044018, 0, 0.00211407316]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [-15, 15], z: [-20, 90]}
  - name: RightHandMiddle2
    parent: RightHandMiddle1
    offset: [-0.0406938792, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [0, 110]}
  - name: RightHandMiddle3
    parent: RightHandMiddle2
    offset: [-0.0296115132, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [0, 80]}
  - name: RightHandRing1
    parent: RightHand
    offset: [-0.0945345762, -0.00107425655, -0.0182623613]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [-15, 20], z: [-20, 90]}
  - name: RightHandRing2
    parent: RightHandRing1
    offset: [-0.0442558872, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [0, 110]}
  - name: RightHandRing3
    parent: RightHandRing2
    offset: [-0.0283775205, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [0, 80]}
  - name: RightHandPinky1
    parent: RightHand
    offset: [-0.085541125, -0.00427705625, -0.0363549781]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [-15, 30], z: [-20, 90]}
  - name: RightHandPinky2
    parent: RightHandPinky1
    offset: [-0.0350881852, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [0, 110]}
  - name: RightHandPinky3
    parent: RightHandPinky2
    offset: [-0.0204169156, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [0, 80]}
  - name: LeftUpLeg
    parent: Hips
    offset: [0.0960503083, -0.0640335388, 0]
    rotation_order: ZXY
    limits: {x: [-120, 30], y: [-40, 40], z: [-20, 45]}
  - name: LeftLeg
    parent: LeftUpLeg
    offset: [0, -0.452697001, 0]
    rotation_order: ZXY
    limits: {x: [0, 140], y: [0, 0], z: [0, 0]}
  - name: LeftFoot
    parent: LeftLeg
    offset: [0, -0.443655198, 0]
    rotation_order: ZXY
    limits: {x: [-45, 30], y: [0, 0], z: [-20, 20]}
  - name: RightUpLeg
    parent: Hips
    offset: [-0.0832457311, -0.0554971541, 0]
    rotation_order: ZXY
    limits: {x: [-120, 30], y: [-40, 40], z: [-45, 20]}
  - name: RightLeg
    parent: RightUpLeg
    offset: [0, -0.391209041, 0]
    rotation_order: ZXY
    limits: {x: [0, 140], y: [0, 0], z: [0, 0]}
  - name: RightFoot
    parent: RightLeg
    offset: [0, -0.444882824, 0]
    rotation_order: ZXY
    limits: {x: [-45, 30], y: [0, 0], z: [-20, 20]}
end_sites:
  - {name: HeadTop, parent: Head, offset: [0, 0.180772497, 0.0212673526]}
  - {name: LeftHandThumbTip, parent: LeftHandThumb3, offset: [0.0293907855, 0, 0]}
  - {name: LeftHandIndexTip, parent: LeftHandIndex3, offset: [0.0214236533, 0, 0]}
  - {name: LeftHandMiddleTip, parent: LeftHandMiddle3, offset: [0.0221338006, 0, 0]}
  - {name: LeftHandRingTip, parent: LeftHandRing3, offset: [0.0215470702, 0, 0]}
  - {name: LeftHandPinkyTip, parent: LeftHandPinky3, offset: [0.0165258369, 0, 0]}
  - {name: RightHandThumbTip, parent: RightHandThumb3, offset: [-0.028860184, 0, 0]}
  - {name: RightHandIndexTip, parent: RightHandIndex3, offset: [-0.0219094109, 0, 0]}
  - {name: RightHandMiddleTip, parent: RightHandMiddle3, offset: [-0.0228118107, 0, 0]}
  - {name: RightHandRingTip, parent: RightHandRing3, offset: [-0.0181636806, 0, 0]}
  - {name: RightHandPinkyTip, parent: RightHandPinky3, offset: [-0.0163022495, 0, 0]}
  - {name: LeftToeEnd, parent: LeftFoot, offset: [0, -0.0792616951, 0.147955164]}
  - {name: RightToeEnd, parent: RightFoot, offset: [0, -0.0712237304, 0.132950963]}
