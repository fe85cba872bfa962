# closecap raw session (docs/session_format.md); written by closecap-record only
format_version: 1
id: "s01"
date: "2026-12-13T03:00:00Z"
notes: "synthetic session written by closecap-synth from s01.yaml (seed 101); ground truth in gt/"
devices:
  liberty:
    port: "/dev/ttyUSB0"
    identification: "Polhemus LIBERTY 16 (simulated by closecap-synth) serial 0000"
    commands: ["F0", "U1", "R4", "O*,2,7,8,9,1", "H*,1,0,0", "Q0", "C"]
    units: cm
    items: [2, 7, 8, 9, 1]
    rate_hz: 240
    hemisphere: [1, 0, 0]
    stations: [1, 2, 3, 4, 5]
  kinect:
    source: "synthetic"
    serial: "closecap-synth"
    color_width: 640
    color_height: 480
    depth_width: 640
    depth_height: 480
    fps: 30
    intrinsics: kinect/intrinsics.yaml
recordings:
  - label: fieldcal_r0c0
    kind: field_calibration
    start_host_ns: 3600000000000
    stop_host_ns: 3600307965400
    start_wall_ns: 1797130800000000000
    complete: true
    stop_reason: "duration"
    liberty_bytes: 27955
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    files:
      - "liberty/fieldcal_r0c0.txt"
      - "liberty/fieldcal_r0c0.idx"
  - label: fieldcal_r0c1
    kind: field_calibration
    start_host_ns: 3602307965400
    stop_host_ns: 3602618467433
    start_wall_ns: 1797130802307965400
    complete: true
    stop_reason: "duration"
    liberty_bytes: 27965
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    files:
      - "liberty/fieldcal_r0c1.txt"
      - "liberty/fieldcal_r0c1.idx"
  - label: fieldcal_r0c2
    kind: field_calibration
    start_host_ns: 3604618467433
    stop_host_ns: 3604929358099
    start_wall_ns: 1797130804618467433
    complete: true
    stop_reason: "duration"
    liberty_bytes: 27965
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    files:
      - "liberty/fieldcal_r0c2.txt"
      - "liberty/fieldcal_r0c2.idx"
  - label: fieldcal_r0c3
    kind: field_calibration
    start_host_ns: 3606929358099
    stop_host_ns: 3607236370011
    start_wall_ns: 1797130806929358099
    complete: true
    stop_reason: "duration"
    liberty_bytes: 27955
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    files:
      - "liberty/fieldcal_r0c3.txt"
      - "liberty/fieldcal_r0c3.idx"
  - label: fieldcal_r0c4
    kind: field_calibration
    start_host_ns: 3609236370011
    stop_host_ns: 3609544023841
    start_wall_ns: 1797130809236370011
    complete: true
    stop_reason: "duration"
    liberty_bytes: 27955
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    files:
      - "liberty/fieldcal_r0c4.txt"
      - "liberty/fieldcal_r0c4.idx"
  - label: fieldcal_r1c0
    kind: field_calibration
    start_host_ns: 3611544023841
    stop_host_ns: 3611852406352
    start_wall_ns: 1797130811544023841
    complete: true
    stop_reason: "duration"
    liberty_bytes: 27955
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    files:
      - "liberty/fieldcal_r1c0.txt"
      - "liberty/fieldcal_r1c0.idx"
  - label: fieldcal_r1c1
    kind: field_calibration
    start_host_ns: 3613852406352
    stop_host_ns: 3614162691370
    start_wall_ns: 1797130813852406352
    complete: true
    stop_reason: "duration"
    liberty_bytes: 27965
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    files:
      - "liberty/fieldcal_r1c1.txt"
      - "liberty/fieldcal_r1c1.idx"
  - label: fieldcal_r1c2
    kind: field_calibration
    start_host_ns: 3616162691370
    stop_host_ns: 3616469895043
    start_wall_ns: 1797130816162691370
    complete: true
    stop_reason: "duration"
    liberty_bytes: 27955
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    files:
      - "liberty/fieldcal_r1c2.txt"
      - "liberty/fieldcal_r1c2.idx"
  - label: fieldcal_r1c3
    kind: field_calibration
    start_host_ns: 3618469895043
    stop_host_ns: 3618779525495
    start_wall_ns: 1797130818469895043
    complete: true
    stop_reason: "duration"
    liberty_bytes: 27965
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    files:
      - "liberty/fieldcal_r1c3.txt"
      - "liberty/fieldcal_r1c3.idx"
  - label: fieldcal_r1c4
    kind: field_calibration
    start_host_ns: 3620779525495
    stop_host_ns: 3621088340252
    start_wall_ns: 1797130820779525495
    complete: true
    stop_reason: "duration"
    liberty_bytes: 27955
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    files:
      - "liberty/fieldcal_r1c4.txt"
      - "liberty/fieldcal_r1c4.idx"
  - label: fieldcal_r2c0
    kind: field_calibration
    start_host_ns: 3623088340252
    stop_host_ns: 3623397821504
    start_wall_ns: 1797130823088340252
    complete: true
    stop_reason: "duration"
    liberty_bytes: 27955
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    files:
      - "liberty/fieldcal_r2c0.txt"
      - "liberty/fieldcal_r2c0.idx"
  - label: fieldcal_r2c1
    kind: field_calibration
    start_host_ns: 3625397821504
    stop_host_ns: 3625707291795
    start_wall_ns: 1797130825397821504
    complete: true
    stop_reason: "duration"
    liberty_bytes: 27965
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    files:
      - "liberty/fieldcal_r2c1.txt"
      - "liberty/fieldcal_r2c1.idx"
  - label: fieldcal_r2c2
    kind: field_calibration
    start_host_ns: 3627707291795
    stop_host_ns: 3628014605782
    start_wall_ns: 1797130827707291795
    complete: true
    stop_reason: "duration"
    liberty_bytes: 27955
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    files:
      - "liberty/fieldcal_r2c2.txt"
      - "liberty/fieldcal_r2c2.idx"
  - label: fieldcal_r2c3
    kind: field_calibration
    start_host_ns: 3630014605782
    stop_host_ns: 3630323868515
    start_wall_ns: 1797130830014605782
    complete: true
    stop_reason: "duration"
    liberty_bytes: 27955
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    files:
      - "liberty/fieldcal_r2c3.txt"
      - "liberty/fieldcal_r2c3.idx"
  - label: fieldcal_r2c4
    kind: field_calibration
    start_host_ns: 3632323868515
    stop_host_ns: 3632633209989
    start_wall_ns: 1797130832323868515
    complete: true
    stop_reason: "duration"
    liberty_bytes: 27965
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    files:
      - "liberty/fieldcal_r2c4.txt"
      - "liberty/fieldcal_r2c4.idx"
  - label: fieldcal_r3c0
    kind: field_calibration
    start_host_ns: 3634633209989
    stop_host_ns: 3634942419734
    start_wall_ns: 1797130834633209989
    complete: true
    stop_reason: "duration"
    liberty_bytes: 27965
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    files:
      - "liberty/fieldcal_r3c0.txt"
      - "liberty/fieldcal_r3c0.idx"
  - label: fieldcal_r3c1
    kind: field_calibration
    start_host_ns: 3636942419734
    stop_host_ns: 3637250920315
    start_wall_ns: 1797130836942419734
    complete: true
    stop_reason: "duration"
    liberty_bytes: 27955
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    files:
      - "liberty/fieldcal_r3c1.txt"
      - "liberty/fieldcal_r3c1.idx"
  - label: fieldcal_r3c2
    kind: field_calibration
    start_host_ns: 3639250920315
    stop_host_ns: 3639561843380
    start_wall_ns: 1797130839250920315
    complete: true
    stop_reason: "duration"
    liberty_bytes: 27965
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    files:
      - "liberty/fieldcal_r3c2.txt"
      - "liberty/fieldcal_r3c2.idx"
  - label: fieldcal_r3c3
    kind: field_calibration
    start_host_ns: 3641561843380
    stop_host_ns: 3641869225896
    start_wall_ns: 1797130841561843380
    complete: true
    stop_reason: "duration"
    liberty_bytes: 27955
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    files:
      - "liberty/fieldcal_r3c3.txt"
      - "liberty/fieldcal_r3c3.idx"
  - label: fieldcal_r3c4
    kind: field_calibration
    start_host_ns: 3643869225896
    stop_host_ns: 3644177730543
    start_wall_ns: 1797130843869225896
    complete: true
    stop_reason: "duration"
    liberty_bytes: 27955
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    files:
      - "liberty/fieldcal_r3c4.txt"
      - "liberty/fieldcal_r3c4.idx"
  - label: fieldcal_r4c0
    kind: field_calibration
    start_host_ns: 3646177730543
    stop_host_ns: 3646485656311
    start_wall_ns: 1797130846177730543
    complete: true
    stop_reason: "duration"
    liberty_bytes: 27955
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    files:
      - "liberty/fieldcal_r4c0.txt"
      - "liberty/fieldcal_r4c0.idx"
  - label: fieldcal_r4c1
    kind: field_calibration
    start_host_ns: 3648485656311
    stop_host_ns: 3648795524062
    start_wall_ns: 1797130848485656311
    complete: true
    stop_reason: "duration"
    liberty_bytes: 27965
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    files:
      - "liberty/fieldcal_r4c1.txt"
      - "liberty/fieldcal_r4c1.idx"
  - label: fieldcal_r4c2
    kind: field_calibration
    start_host_ns: 3650795524062
    stop_host_ns: 3651105209192
    start_wall_ns: 1797130850795524062
    complete: true
    stop_reason: "duration"
    liberty_bytes: 27965
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    files:
      - "liberty/fieldcal_r4c2.txt"
      - "liberty/fieldcal_r4c2.idx"
  - label: fieldcal_r4c3
    kind: field_calibration
    start_host_ns: 3653105209192
    stop_host_ns: 3653413555093
    start_wall_ns: 1797130853105209192
    complete: true
    stop_reason: "duration"
    liberty_bytes: 27955
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    files:
      - "liberty/fieldcal_r4c3.txt"
      - "liberty/fieldcal_r4c3.idx"
  - label: fieldcal_r4c4
    kind: field_calibration
    start_host_ns: 3655413555093
    stop_host_ns: 3655724600915
    start_wall_ns: 1797130855413555093
    complete: true
    stop_reason: "duration"
    liberty_bytes: 27965
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    files:
      - "liberty/fieldcal_r4c4.txt"
      - "liberty/fieldcal_r4c4.idx"
  - label: landmarks
    kind: landmarks
    start_host_ns: 3657724600915
    stop_host_ns: 3658735287604
    start_wall_ns: 1797130857724600915
    complete: true
    stop_reason: "duration"
    liberty_bytes: 149416
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    stations: [1, 2, 3, 4, 5, 6, 7, 8]
    files:
      - "liberty/landmarks.txt"
      - "liberty/landmarks.idx"
  - label: world_scan
    kind: world_scan
    start_host_ns: 3660735287604
    stop_host_ns: 3662942770435
    start_wall_ns: 1797130860735287604
    complete: true
    stop_reason: "duration"
    liberty_bytes: 331400
    kinect_frames_offered: 66
    kinect_frames_written: 4
    kinect_frames_dropped: 62
    stations: [1, 2, 3, 4, 5, 6, 7, 8]
    files:
      - "liberty/world_scan.txt"
      - "liberty/world_scan.idx"
      - "kinect/world_scan/frames.csv"
  - label: scan_bottle
    kind: object_scan
    start_host_ns: 3664942770435
    stop_host_ns: 3669251956703
    start_wall_ns: 1797130864942770435
    complete: true
    stop_reason: "duration"
    liberty_bytes: 81281
    kinect_frames_offered: 129
    kinect_frames_written: 20
    kinect_frames_dropped: 109
    stations: [13]
    files:
      - "liberty/scan_bottle.txt"
      - "liberty/scan_bottle.idx"
      - "kinect/scan_bottle/frames.csv"
  - label: scan_cup
    kind: object_scan
    start_host_ns: 3671251956703
    stop_host_ns: 3675559814859
    start_wall_ns: 1797130871251956703
    complete: true
    stop_reason: "duration"
    liberty_bytes: 81276
    kinect_frames_offered: 129
    kinect_frames_written: 26
    kinect_frames_dropped: 103
    stations: [14]
    files:
      - "liberty/scan_cup.txt"
      - "liberty/scan_cup.idx"
      - "kinect/scan_cup/frames.csv"
  - label: t01
    kind: take
    start_host_ns: 3677559814859
    stop_host_ns: 3682570275355
    start_wall_ns: 1797130877559814859
    complete: true
    stop_reason: "duration"
    liberty_bytes: 1326024
    kinect_frames_offered: 12
    kinect_frames_written: 12
    kinect_frames_dropped: 0
    stations: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14]
    files:
      - "liberty/t01.txt"
      - "liberty/t01.idx"
      - "kinect/t01/frames.csv"
  - label: t02
    kind: take
    start_host_ns: 3684570275355
    stop_host_ns: 3689582682150
    start_wall_ns: 1797130884570275355
    complete: true
    stop_reason: "duration"
    liberty_bytes: 1326094
    kinect_frames_offered: 12
    kinect_frames_written: 12
    kinect_frames_dropped: 0
    stations: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14]
    files:
      - "liberty/t02.txt"
      - "liberty/t02.idx"
      - "kinect/t02/frames.csv"
  - label: t03
    kind: take
    start_host_ns: 3691582682150
    stop_host_ns: 3696593461097
    start_wall_ns: 1797130891582682150
    complete: true
    stop_reason: "duration"
    liberty_bytes: 1326094
    kinect_frames_offered: 12
    kinect_frames_written: 12
    kinect_frames_dropped: 0
    stations: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14]
    files:
      - "liberty/t03.txt"
      - "liberty/t03.idx"
      - "kinect/t03/frames.csv"
  - label: rom
    kind: actor_calibration
    start_host_ns: 3698593461097
    stop_host_ns: 3710603999125
    start_wall_ns: 1797130898593461097
    complete: true
    stop_reason: "duration"
    liberty_bytes: 2755260
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    stations: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12]
    files:
      - "liberty/rom.txt"
      - "liberty/rom.idx"
