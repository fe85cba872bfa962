# TRUE actor of this session (closecap-synth actor.morphology, seed 101): the nominal file with every bone scaled and the sensor placements perturbed.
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
    offset: [0, 0.106016897, 0]
    rotation_order: ZXY
    limits: {x: [-30, 60], y: [-40, 40], z: [-30, 30]}
  - name: Spine1
    parent: Spine
    offset: [0, 0.140825268, 0]
    rotation_order: ZXY
    limits: {x: [-20, 40], y: [-30, 30], z: [-20, 20]}
  - name: Neck
    parent: Spine1
    offset: [0, 0.241048773, 0]
    rotation_order: ZXY
    limits: {x: [-40, 60], y: [-70, 70], z: [-40, 40]}
  - name: Head
    parent: Neck
    offset: [0, 0.108882733, 0.0108882733]
    rotation_order: ZXY
    limits: {x: [-30, 40], y: [-40, 40], z: [-20, 20]}
  - name: LeftShoulder
    parent: Spine1
    offset: [0.0326409641, 0.174085142, 0.0108803214]
    rotation_order: YZX
    limits: {x: [0, 0], y: [-20, 15], z: [-10, 25]}
  - name: LeftArm
    parent: LeftShoulder
    offset: [0.139837407, 0, 0]
    rotation_order: YZX
    limits: {x: [-80, 90], y: [-130, 40], z: [-95, 90]}
  - name: LeftForeArm
    parent: LeftArm
    offset: [0.294204486, 0, 0]
    rotation_order: YXZ
    limits: {x: [-85, 85], y: [-145, 0], z: [0, 0]}
  - name: LeftHand
    parent: LeftForeArm
    offset: [0.273140782, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [-20, 30], z: [-80, 70]}
  - name: LeftHandThumb1
    parent: LeftHand
    offset: [0.0203267175, -0.0110873004, 0.0203267175]
    rotation_order: ZYX
    limits: {x: [-20, 30], y: [-30, 30], z: [-50, 20]}
    orient: [0.960931359, 0.119578045, -0.243905091, 0.0531255199]
  - name: LeftHandThumb2
    parent: LeftHandThumb1
    offset: [0.042566503, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [-10, 10], z: [-60, 10]}
  - name: LeftHandThumb3
    parent: LeftHandThumb2
    offset: [0.0296618987, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [-80, 15]}
  - name: LeftHandIndex1
    parent: LeftHand
    offset: [0.0962634886, 0, 0.023531075]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [-15, 20], z: [-90, 20]}
  - name: LeftHandIndex2
    parent: LeftHandIndex1
    offset: [0.0375108032, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [-110, 0]}
  - name: LeftHandIndex3
    parent: LeftHandIndex2
    offset: [0.02529953, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [-80, 0]}
  - name: LeftHandMiddle1
    parent: LeftHand
    offset: [0.0990946071, 0, 0.00213106682]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [-15, 15], z: [-90, 20]}
  - name: LeftHandMiddle2
    parent: LeftHandMiddle1
    offset: [0.0474952824, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [-110, 0]}
  - name: LeftHandMiddle3
    parent: LeftHandMiddle2
    offset: [0.0252086258, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [-80, 0]}
  - name: LeftHandRing1
    parent: LeftHand
    offset: [0.0823765628, -0.000936097305, -0.0159136542]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [-20, 15], z: [-90, 20]}
  - name: LeftHandRing2
    parent: LeftHandRing1
    offset: [0.0382898402, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [-110, 0]}
  - name: LeftHandRing3
    parent: LeftHandRing2
    offset: [0.0244752667, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [-80, 0]}
  - name: LeftHandPinky1
    parent: LeftHand
    offset: [0.0735799375, -0.00367899687, -0.0312714734]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [-30, 15], z: [-90, 20]}
  - name: LeftHandPinky2
    parent: LeftHandPinky1
    offset: [0.0351560388, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [-110, 0]}
  - name: LeftHandPinky3
    parent: LeftHandPinky2
    offset: [0.0177215757, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [-80, 0]}
  - name: RightShoulder
    parent: Spine1
    offset: [-0.0279435883, 0.149032471, 0.00931452944]
    rotation_order: YZX
    limits: {x: [0, 0], y: [-15, 20], z: [-25, 10]}
  - name: RightArm
    parent: RightShoulder
    offset: [-0.141361892, 0, 0]
    rotation_order: YZX
    limits: {x: [-80, 90], y: [-40, 130], z: [-90, 95]}
  - name: RightForeArm
    parent: RightArm
    offset: [-0.25795994, 0, 0]
    rotation_order: YXZ
    limits: {x: [-85, 85], y: [0, 145], z: [0, 0]}
  - name: RightHand
    parent: RightForeArm
    offset: [-0.233537332, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [-30, 20], z: [-70, 80]}
  - name: RightHandThumb1
    parent: RightHand
    offset: [-0.0208033319, -0.0113472719, 0.0208033319]
    rotation_order: ZYX
    limits: {x: [-20, 30], y: [-30, 30], z: [-20, 50]}
    orient: [0.960931359, 0.119578045, 0.243905091, -0.0531255199]
  - name: RightHandThumb2
    parent: RightHandThumb1
    offset: [-0.0420336911, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [-10, 10], z: [-10, 60]}
  - name: RightHandThumb3
    parent: RightHandThumb2
    offset: [-0.0347823062, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [-15, 80]}
  - name: RightHandIndex1
    parent: RightHand
    offset: [-0.08332866, 0, 0.020369228]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [-20, 15], z: [-20, 90]}
  - name: RightHandIndex2
    parent: RightHandIndex1
    offset: [-0.0371978677, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [0, 110]}
  - name: RightHandIndex3
    parent: RightHandIndex2
    offset: [-0.0251472884, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [0, 80]}
  - name: RightHandMiddle1
    parent: RightHand
    offset: [-0.0840221419, 0, 0.00180692778]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [-15, 15], z: [-20, 90]}
  - name: RightHandMiddle2
    parent: RightHandMiddle1
    offset: [-0.047258075, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [0, 110]}
  - name: RightHandMiddle3
    parent: RightHandMiddle2
    offset: [-0.0255362073, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [0, 80]}
  - name: RightHandRing1
    parent: RightHand
    offset: [-0.0823877921, -0.00093622491, -0.0159158235]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [-15, 20], z: [-20, 90]}
  - name: RightHandRing2
    parent: RightHandRing1
    offset: [-0.0380782837, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [0, 110]}
  - name: RightHandRing3
    parent: RightHandRing2
    offset: [-0.0239502907, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [0, 80]}
  - name: RightHandPinky1
    parent: RightHand
    offset: [-0.0731710632, -0.00365855316, -0.0310977019]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [-15, 30], z: [-20, 90]}
  - name: RightHandPinky2
    parent: RightHandPinky1
    offset: [-0.0350418968, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [0, 110]}
  - name: RightHandPinky3
    parent: RightHandPinky2
    offset: [-0.0176448994, 0, 0]
    rotation_order: ZYX
    limits: {x: [0, 0], y: [0, 0], z: [0, 80]}
  - name: LeftUpLeg
    parent: Hips
    offset: [0.0819012189, -0.0546008126, 0]
    rotation_order: ZXY
    limits: {x: [-120, 30], y: [-40, 40], z: [-20, 45]}
  - name: LeftLeg
    parent: LeftUpLeg
    offset: [0, -0.405156672, 0]
    rotation_order: ZXY
    limits: {x: [0, 140], y: [0, 0], z: [0, 0]}
  - name: LeftFoot
    parent: LeftLeg
    offset: [0, -0.448383475, 0]
    rotation_order: ZXY
    limits: {x: [-45, 30], y: [0, 0], z: [-20, 20]}
  - name: RightUpLeg
    parent: Hips
    offset: [-0.0846999778, -0.0564666518, 0]
    rotation_order: ZXY
    limits: {x: [-120, 30], y: [-40, 40], z: [-45, 20]}
  - name: RightLeg
    parent: RightUpLeg
    offset: [0, -0.391470427, 0]
    rotation_order: ZXY
    limits: {x: [0, 140], y: [0, 0], z: [0, 0]}
  - name: RightFoot
    parent: RightLeg
    offset: [0, -0.451542237, 0]
    rotation_order: ZXY
    limits: {x: [-45, 30], y: [0, 0], z: [-20, 20]}
end_sites:
  - {name: HeadTop, parent: Head, offset: [0, 0.186235257, 0.0219100302]}
  - {name: LeftHandThumbTip, parent: LeftHandThumb3, offset: [0.0252265748, 0, 0]}
  - {name: LeftHandIndexTip, parent: LeftHandIndex3, offset: [0.018064571, 0, 0]}
  - {name: LeftHandMiddleTip, parent: LeftHandMiddle3, offset: [0.0190396363, 0, 0]}
  - {name: LeftHandRingTip, parent: LeftHandRing3, offset: [0.0181221374, 0, 0]}
  - {name: LeftHandPinkyTip, parent: LeftHandPinky3, offset: [0.0169920726, 0, 0]}
  - {name: RightHandThumbTip, parent: RightHandThumb3, offset: [-0.0290311597, 0, 0]}
  - {name: RightHandIndexTip, parent: RightHandIndex3, offset: [-0.0187946915, 0, 0]}
  - {name: RightHandMiddleTip, parent: RightHandMiddle3, offset: [-0.0223283675, 0, 0]}
  - {name: RightHandRingTip, parent: RightHandRing3, offset: [-0.0219911775, 0, 0]}
  - {name: RightHandPinkyTip, parent: RightHandPinky3, offset: [-0.01696368, 0, 0]}
  - {name: LeftToeEnd, parent: LeftFoot, offset: [0, -0.0819997752, 0.153066247]}
  - {name: RightToeEnd, parent: RightFoot, offset: [0, -0.0686535989, 0.128153385]}
