# closecap raw session (docs/session_format.md); written by closecap-record only
format_version: 1
id: "s03"
date: "2026-12-13T03:00:00Z"
notes: "synthetic session written by closecap-synth from s03.yaml (seed 103); ground truth in gt/"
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
  - label: calib
    kind: camera_calibration
    start_host_ns: 3600000000000
    stop_host_ns: 3608199999999
    start_wall_ns: 1797130800000000000
    complete: true
    stop_reason: "duration"
    liberty_bytes: 0
    kinect_frames_offered: 246
    kinect_frames_written: 16
    kinect_frames_dropped: 230
    files:
      - "kinect/calib/frames.csv"
  - label: fieldcal_r0c0
    kind: field_calibration
    start_host_ns: 3610199999999
    stop_host_ns: 3610509011024
    start_wall_ns: 1797130810199999999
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
    start_host_ns: 3612509011024
    stop_host_ns: 3612817716320
    start_wall_ns: 1797130812509011024
    complete: true
    stop_reason: "duration"
    liberty_bytes: 27955
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    files:
      - "liberty/fieldcal_r0c1.txt"
      - "liberty/fieldcal_r0c1.idx"
  - label: fieldcal_r0c2
    kind: field_calibration
    start_host_ns: 3614817716320
    stop_host_ns: 3615128404257
    start_wall_ns: 1797130814817716320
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
    start_host_ns: 3617128404257
    stop_host_ns: 3617436397324
    start_wall_ns: 1797130817128404257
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
    start_host_ns: 3619436397324
    stop_host_ns: 3619745482475
    start_wall_ns: 1797130819436397324
    complete: true
    stop_reason: "duration"
    liberty_bytes: 27965
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    files:
      - "liberty/fieldcal_r0c4.txt"
      - "liberty/fieldcal_r0c4.idx"
  - label: fieldcal_r1c0
    kind: field_calibration
    start_host_ns: 3621745482475
    stop_host_ns: 3622054043269
    start_wall_ns: 1797130821745482475
    complete: true
    stop_reason: "duration"
    liberty_bytes: 27965
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    files:
      - "liberty/fieldcal_r1c0.txt"
      - "liberty/fieldcal_r1c0.idx"
  - label: fieldcal_r1c1
    kind: field_calibration
    start_host_ns: 3624054043269
    stop_host_ns: 3624364255791
    start_wall_ns: 1797130824054043269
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
    start_host_ns: 3626364255791
    stop_host_ns: 3626671959737
    start_wall_ns: 1797130826364255791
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
    start_host_ns: 3628671959737
    stop_host_ns: 3628981077518
    start_wall_ns: 1797130828671959737
    complete: true
    stop_reason: "duration"
    liberty_bytes: 27955
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    files:
      - "liberty/fieldcal_r1c3.txt"
      - "liberty/fieldcal_r1c3.idx"
  - label: fieldcal_r1c4
    kind: field_calibration
    start_host_ns: 3630981077518
    stop_host_ns: 3631290548897
    start_wall_ns: 1797130830981077518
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
    start_host_ns: 3633290548897
    stop_host_ns: 3633597844102
    start_wall_ns: 1797130833290548897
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
    start_host_ns: 3635597844102
    stop_host_ns: 3635904149956
    start_wall_ns: 1797130835597844102
    complete: true
    stop_reason: "duration"
    liberty_bytes: 27955
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    files:
      - "liberty/fieldcal_r2c1.txt"
      - "liberty/fieldcal_r2c1.idx"
  - label: fieldcal_r2c2
    kind: field_calibration
    start_host_ns: 3637904149956
    stop_host_ns: 3638212999365
    start_wall_ns: 1797130837904149956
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
    start_host_ns: 3640212999365
    stop_host_ns: 3640519887315
    start_wall_ns: 1797130840212999365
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
    start_host_ns: 3642519887315
    stop_host_ns: 3642830097542
    start_wall_ns: 1797130842519887315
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
    start_host_ns: 3644830097542
    stop_host_ns: 3645140862332
    start_wall_ns: 1797130844830097542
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
    start_host_ns: 3647140862332
    stop_host_ns: 3647449348685
    start_wall_ns: 1797130847140862332
    complete: true
    stop_reason: "duration"
    liberty_bytes: 27965
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    files:
      - "liberty/fieldcal_r3c1.txt"
      - "liberty/fieldcal_r3c1.idx"
  - label: fieldcal_r3c2
    kind: field_calibration
    start_host_ns: 3649449348685
    stop_host_ns: 3649758289790
    start_wall_ns: 1797130849449348685
    complete: true
    stop_reason: "duration"
    liberty_bytes: 27955
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    files:
      - "liberty/fieldcal_r3c2.txt"
      - "liberty/fieldcal_r3c2.idx"
  - label: fieldcal_r3c3
    kind: field_calibration
    start_host_ns: 3651758289790
    stop_host_ns: 3652067501492
    start_wall_ns: 1797130851758289790
    complete: true
    stop_reason: "duration"
    liberty_bytes: 27965
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    files:
      - "liberty/fieldcal_r3c3.txt"
      - "liberty/fieldcal_r3c3.idx"
  - label: fieldcal_r3c4
    kind: field_calibration
    start_host_ns: 3654067501492
    stop_host_ns: 3654376312844
    start_wall_ns: 1797130854067501492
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
    start_host_ns: 3656376312844
    stop_host_ns: 3656683223064
    start_wall_ns: 1797130856376312844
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
    start_host_ns: 3658683223064
    stop_host_ns: 3658990671432
    start_wall_ns: 1797130858683223064
    complete: true
    stop_reason: "duration"
    liberty_bytes: 27955
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    files:
      - "liberty/fieldcal_r4c1.txt"
      - "liberty/fieldcal_r4c1.idx"
  - label: fieldcal_r4c2
    kind: field_calibration
    start_host_ns: 3660990671432
    stop_host_ns: 3661296569252
    start_wall_ns: 1797130860990671432
    complete: true
    stop_reason: "duration"
    liberty_bytes: 27955
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    files:
      - "liberty/fieldcal_r4c2.txt"
      - "liberty/fieldcal_r4c2.idx"
  - label: fieldcal_r4c3
    kind: field_calibration
    start_host_ns: 3663296569252
    stop_host_ns: 3663605616040
    start_wall_ns: 1797130863296569252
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
    start_host_ns: 3665605616040
    stop_host_ns: 3665913321894
    start_wall_ns: 1797130865605616040
    complete: true
    stop_reason: "duration"
    liberty_bytes: 27955
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    files:
      - "liberty/fieldcal_r4c4.txt"
      - "liberty/fieldcal_r4c4.idx"
  - label: landmarks
    kind: landmarks
    start_host_ns: 3667913321894
    stop_host_ns: 3668923429958
    start_wall_ns: 1797130867913321894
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
    start_host_ns: 3670923429958
    stop_host_ns: 3673134518580
    start_wall_ns: 1797130870923429958
    complete: true
    stop_reason: "duration"
    liberty_bytes: 331432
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
    start_host_ns: 3675134518580
    stop_host_ns: 3679441336533
    start_wall_ns: 1797130875134518580
    complete: true
    stop_reason: "duration"
    liberty_bytes: 81276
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
    start_host_ns: 3681441336533
    stop_host_ns: 3685750795872
    start_wall_ns: 1797130881441336533
    complete: true
    stop_reason: "duration"
    liberty_bytes: 81281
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
    start_host_ns: 3687750795872
    stop_host_ns: 3692762946066
    start_wall_ns: 1797130887750795872
    complete: true
    stop_reason: "duration"
    liberty_bytes: 1326094
    kinect_frames_offered: 12
    kinect_frames_written: 12
    kinect_frames_dropped: 0
    stations: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14]
    files:
      - "liberty/t01.txt"
      - "liberty/t01.idx"
      - "kinect/t01/frames.csv"
  - label: rom
    kind: actor_calibration
    start_host_ns: 3694762946066
    stop_host_ns: 3706774759015
    start_wall_ns: 1797130894762946066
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
