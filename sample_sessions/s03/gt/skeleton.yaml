# TRUE actor of this session (closecap-synth actor.morphology, seed 103): the nominal file with every bone scaled and the sensor placements perturbed.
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
    offset: [0, 0.108409612, 0]
    rotation_order: ZXY
    limits: {x: [-30, 60], y: [-40, 40], z: [-30, 30]}
  - name: Spine1
    parent: Spine
    offset: [0, 0.138432365, 0]
    rotation_order: ZXY
    limits: {x: [-20, 40], y: [-30, 30], z: [-20, 20]}
  - name: Neck
    parent: Spine1
    offset: [0, 0.233793178, 0]
    rotation_order: ZXY
    limits: {x: [-40, 60], y: [-70, 70], z: [-40, 40]}
  - name: Head
    parent: Neck
    offset: [0, 0.0911569158, 0.00911569158]
    rotation_order: ZXY
    limits: {x: [-30, 40], y: [-40, 40], z: [-20, 20]}
  - name: LeftShoulder
    parent: Spine1
    offset: [0.0283807865, 0.151364194, 0.00946026215]
    rotation_order: YZX
    limits: {x: [0, 0], y: [-20, 15], z: [-10, 25]}
  - name: LeftArm
    parent: LeftShoulder
    offset: [0.158389326, 0, 0]
    rotation_order: YZX
    limits: {x: [-80, 90], y: [-130, 40], z: [-95, 90]}
  - name: LeftForeArm
    parent: LeftArm
    offset: [0.263596823, 0, 0]
    rotation_order: YXZ
    limits: {x: [-85, 85], y: [-145, 0], z: [0, 0]}
  - name: LeftHand
    parent: LeftForeArm
    offset: [0.232027979, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [-20, 30], z: [-80, 70]}
  - name: LeftHandThumb1
    parent: LeftHand
    offset: [0.0204736905, -0.0111674676, 0.0204736905]
    rotation_order: ZYX
    limits: {x: [-20, 30], y: [-30, 30], z: [-50, 20]}
    orient: [0.960931359, 0.119578045, -0.243905091, 0.0531255199]
  - name: LeftHandThumb2
    parent: LeftHandThumb1
    offset: [0.0487923036, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [-10, 10], z: [-60, 10]}
  - name: LeftHandThumb3
    parent: LeftHandThumb2
    offset: [0.035078064, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [-80, 15]}
  - name: LeftHandIndex1
    parent: LeftHand
    offset: [0.0828683251, 0, 0.0202567017]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [-15, 20], z: [-90, 20]}
  - name: LeftHandIndex2
    parent: LeftHandIndex1
    offset: [0.037772228, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [-110, 0]}
  - name: LeftHandIndex3
    parent: LeftHandIndex2
    offset: [0.0214443175, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [-80, 0]}
  - name: LeftHandMiddle1
    parent: LeftHand
    offset: [0.100864553, 0, 0.00216913018]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [-15, 15], z: [-90, 20]}
  - name: LeftHandMiddle2
    parent: LeftHandMiddle1
    offset: [0.0494071661, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [-110, 0]}
  - name: LeftHandMiddle3
    parent: LeftHandMiddle2
    offset: [0.0293141922, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [-80, 0]}
  - name: LeftHandRing1
    parent: LeftHand
    offset: [0.0957244119, -0.00108777741, -0.0184922159]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [-20, 15], z: [-90, 20]}
  - name: LeftHandRing2
    parent: LeftHandRing1
    offset: [0.0458049443, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [-110, 0]}
  - name: LeftHandRing3
    parent: LeftHandRing2
    offset: [0.0238839696, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [-80, 0]}
  - name: LeftHandPinky1
    parent: LeftHand
    offset: [0.0867034267, -0.00433517133, -0.0368489563]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [-30, 15], z: [-90, 20]}
  - name: LeftHandPinky2
    parent: LeftHandPinky1
    offset: [0.0362817973, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [-110, 0]}
  - name: LeftHandPinky3
    parent: LeftHandPinky2
    offset: [0.0208736817, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [-80, 0]}
  - name: RightShoulder
    parent: Spine1
    offset: [-0.0318888063, 0.170073634, 0.0106296021]
    rotation_order: YZX
    limits: {x: [0, 0], y: [-15, 20], z: [-25, 10]}
  - name: RightArm
    parent: RightShoulder
    offset: [-0.140882099, 0, 0]
    rotation_order: YZX
    limits: {x: [-80, 90], y: [-40, 130], z: [-90, 95]}
  - name: RightForeArm
    parent: RightArm
    offset: [-0.296804111, 0, 0]
    rotation_order: YXZ
    limits: {x: [-85, 85], y: [0, 145], z: [0, 0]}
  - name: RightHand
    parent: RightForeArm
    offset: [-0.231516018, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [-30, 20], z: [-70, 80]}
  - name: RightHandThumb1
    parent: RightHand
    offset: [-0.0200207353, -0.0109204011, 0.0200207353]
    rotation_order: ZYX
    limits: {x: [-20, 30], y: [-30, 30], z: [-20, 50]}
    orient: [0.960931359, 0.119578045, 0.243905091, -0.0531255199]
  - name: RightHandThumb2
    parent: RightHandThumb1
    offset: [-0.0408083734, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [-10, 10], z: [-10, 60]}
  - name: RightHandThumb3
    parent: RightHandThumb2
    offset: [-0.0296942534, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [-15, 80]}
  - name: RightHandIndex1
    parent: RightHand
    offset: [-0.0828038089, 0, 0.0202409311]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [-20, 15], z: [-20, 90]}
  - name: RightHandIndex2
    parent: RightHandIndex1
    offset: [-0.0372125761, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [0, 110]}
  - name: RightHandIndex3
    parent: RightHandIndex2
    offset: [-0.0210759002, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [0, 80]}
  - name: RightHandMiddle1
    parent: RightHand
    offset: [-0.0868992017, 0, 0.00186880004]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [-15, 15], z: [-20, 90]}
  - name: RightHandMiddle2
    parent: RightHandMiddle1
    offset: [-0.0411477957, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [0, 110]}
  - name: RightHandMiddle3
    parent: RightHandMiddle2
    offset: [-0.0291471344, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [0, 80]}
  - name: RightHandRing1
    parent: RightHand
    offset: [-0.094746523, -0.00107666503, -0.0183033056]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [-15, 20], z: [-20, 90]}
  - name: RightHandRing2
    parent: RightHandRing1
    offset: [-0.0392408442, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [0, 110]}
  - name: RightHandRing3
    parent: RightHandRing2
    offset: [-0.028001336, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [0, 80]}
  - name: RightHandPinky1
    parent: RightHand
    offset: [-0.0749639426, -0.00374819713, -0.0318596756]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [-15, 30], z: [-20, 90]}
  - name: RightHandPinky2
    parent: RightHandPinky1
    offset: [-0.0358689832, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [0, 110]}
  - name: RightHandPinky3
    parent: RightHandPinky2
    offset: [-0.0199952707, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [0, 80]}
  - name: LeftUpLeg
    parent: Hips
    offset: [0.0816742178, -0.0544494785, 0]
    rotation_order: ZXY
    limits: {x: [-120, 30], y: [-40, 40], z: [-20, 45]}
  - name: LeftLeg
    parent: LeftUpLeg
    offset: [0, -0.463895376, 0]
    rotation_order: ZXY
    limits: {x: [0, 140], y: [0, 0], z: [0, 0]}
  - name: LeftFoot
    parent: LeftLeg
    offset: [0, -0.39519452, 0]
    rotation_order: ZXY
    limits: {x: [-45, 30], y: [0, 0], z: [-20, 20]}
  - name: RightUpLeg
    parent: Hips
    offset: [-0.0954392623, -0.0636261749, 0]
    rotation_order: ZXY
    limits: {x: [-120, 30], y: [-40, 40], z: [-45, 20]}
  - name: RightLeg
    parent: RightUpLeg
    offset: [0, -0.399871613, 0]
    rotation_order: ZXY
    limits: {x: [0, 140], y: [0, 0], z: [0, 0]}
  - name: RightFoot
    parent: RightLeg
    offset: [0, -0.445127124, 0]
    rotation_order: ZXY
    limits: {x: [-45, 30], y: [0, 0], z: [-20, 20]}
end_sites:
  - {name: HeadTop, parent: Head, offset: [0, 0.155118818, 0.0182492727]}
  - {name: LeftHandThumbTip, parent: LeftHandThumb3, offset: [0.0249656123, 0, 0]}
  - {name: LeftHandIndexTip, parent: LeftHandIndex3, offset: [0.0183663459, 0, 0]}
  - {name: LeftHandMiddleTip, parent: LeftHandMiddle3, offset: [0.0195317938, 0, 0]}
  - {name: LeftHandRingTip, parent: LeftHandRing3, offset: [0.0181586997, 0, 0]}
  - {name: LeftHandPinkyTip, parent: LeftHandPinky3, offset: [0.0170331607, 0, 0]}
  - {name: RightHandThumbTip, parent: RightHandThumb3, offset: [-0.0249215281, 0, 0]}
  - {name: RightHandIndexTip, parent: RightHandIndex3, offset: [-0.0189436597, 0, 0]}
  - {name: RightHandMiddleTip, parent: RightHandMiddle3, offset: [-0.022080718, 0, 0]}
  - {name: RightHandRingTip, parent: RightHandRing3, offset: [-0.0218729167, 0, 0]}
  - {name: RightHandPinkyTip, parent: RightHandPinky3, offset: [-0.0170139136, 0, 0]}
  - {name: LeftToeEnd, parent: LeftFoot, offset: [0, -0.0684669292, 0.127804935]}
  - {name: RightToeEnd, parent: RightFoot, offset: [0, -0.0683569312, 0.127599605]}
