# closecap raw session (docs/session_format.md); written by closecap-record only
format_version: 1
id: "s02"
date: "2026-12-13T05:00:00Z"
notes: "synthetic session written by closecap-synth from s02.yaml (seed 202); ground truth in gt/"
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
    start_host_ns: 7200000000000
    stop_host_ns: 7200308713536
    start_wall_ns: 1797138000000000000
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
    start_host_ns: 7202308713536
    stop_host_ns: 7202616845874
    start_wall_ns: 1797138002308713536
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
    start_host_ns: 7204616845874
    stop_host_ns: 7204924941818
    start_wall_ns: 1797138004616845874
    complete: true
    stop_reason: "duration"
    liberty_bytes: 27955
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    files:
      - "liberty/fieldcal_r0c2.txt"
      - "liberty/fieldcal_r0c2.idx"
  - label: fieldcal_r0c3
    kind: field_calibration
    start_host_ns: 7206924941818
    stop_host_ns: 7207232942096
    start_wall_ns: 1797138006924941818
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
    start_host_ns: 7209232942096
    stop_host_ns: 7209540010534
    start_wall_ns: 1797138009232942096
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
    start_host_ns: 7211540010534
    stop_host_ns: 7211850645069
    start_wall_ns: 1797138011540010534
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
    start_host_ns: 7213850645069
    stop_host_ns: 7214158616849
    start_wall_ns: 1797138013850645069
    complete: true
    stop_reason: "duration"
    liberty_bytes: 27955
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    files:
      - "liberty/fieldcal_r1c1.txt"
      - "liberty/fieldcal_r1c1.idx"
  - label: fieldcal_r1c2
    kind: field_calibration
    start_host_ns: 7216158616849
    stop_host_ns: 7216468633689
    start_wall_ns: 1797138016158616849
    complete: true
    stop_reason: "duration"
    liberty_bytes: 27965
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    files:
      - "liberty/fieldcal_r1c2.txt"
      - "liberty/fieldcal_r1c2.idx"
  - label: fieldcal_r1c3
    kind: field_calibration
    start_host_ns: 7218468633689
    stop_host_ns: 7218776492234
    start_wall_ns: 1797138018468633689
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
    start_host_ns: 7220776492234
    stop_host_ns: 7221087318419
    start_wall_ns: 1797138020776492234
    complete: true
    stop_reason: "duration"
    liberty_bytes: 27965
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    files:
      - "liberty/fieldcal_r1c4.txt"
      - "liberty/fieldcal_r1c4.idx"
  - label: fieldcal_r2c0
    kind: field_calibration
    start_host_ns: 7223087318419
    stop_host_ns: 7223394653999
    start_wall_ns: 1797138023087318419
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
    start_host_ns: 7225394653999
    stop_host_ns: 7225702882585
    start_wall_ns: 1797138025394653999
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
    start_host_ns: 7227702882585
    stop_host_ns: 7228013261846
    start_wall_ns: 1797138027702882585
    complete: true
    stop_reason: "duration"
    liberty_bytes: 27965
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    files:
      - "liberty/fieldcal_r2c2.txt"
      - "liberty/fieldcal_r2c2.idx"
  - label: fieldcal_r2c3
    kind: field_calibration
    start_host_ns: 7230013261846
    stop_host_ns: 7230321379121
    start_wall_ns: 1797138030013261846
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
    start_host_ns: 7232321379121
    stop_host_ns: 7232628636605
    start_wall_ns: 1797138032321379121
    complete: true
    stop_reason: "duration"
    liberty_bytes: 27955
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    files:
      - "liberty/fieldcal_r2c4.txt"
      - "liberty/fieldcal_r2c4.idx"
  - label: fieldcal_r3c0
    kind: field_calibration
    start_host_ns: 7234628636605
    stop_host_ns: 7234936173015
    start_wall_ns: 1797138034628636605
    complete: true
    stop_reason: "duration"
    liberty_bytes: 27955
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    files:
      - "liberty/fieldcal_r3c0.txt"
      - "liberty/fieldcal_r3c0.idx"
  - label: fieldcal_r3c1
    kind: field_calibration
    start_host_ns: 7236936173015
    stop_host_ns: 7237246080621
    start_wall_ns: 1797138036936173015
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
    start_host_ns: 7239246080621
    stop_host_ns: 7239552689611
    start_wall_ns: 1797138039246080621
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
    start_host_ns: 7241552689611
    stop_host_ns: 7241863457572
    start_wall_ns: 1797138041552689611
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
    start_host_ns: 7243863457572
    stop_host_ns: 7244169701684
    start_wall_ns: 1797138043863457572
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
    start_host_ns: 7246169701684
    stop_host_ns: 7246479624786
    start_wall_ns: 1797138046169701684
    complete: true
    stop_reason: "duration"
    liberty_bytes: 27965
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    files:
      - "liberty/fieldcal_r4c0.txt"
      - "liberty/fieldcal_r4c0.idx"
  - label: fieldcal_r4c1
    kind: field_calibration
    start_host_ns: 7248479624786
    stop_host_ns: 7248790471180
    start_wall_ns: 1797138048479624786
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
    start_host_ns: 7250790471180
    stop_host_ns: 7251100871785
    start_wall_ns: 1797138050790471180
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
    start_host_ns: 7253100871785
    stop_host_ns: 7253407277972
    start_wall_ns: 1797138053100871785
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
    start_host_ns: 7255407277972
    stop_host_ns: 7255717411241
    start_wall_ns: 1797138055407277972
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
    start_host_ns: 7257717411241
    stop_host_ns: 7258726874251
    start_wall_ns: 1797138057717411241
    complete: true
    stop_reason: "duration"
    liberty_bytes: 149384
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    stations: [1, 2, 3, 4, 5, 6, 7, 8]
    files:
      - "liberty/landmarks.txt"
      - "liberty/landmarks.idx"
  - label: world_scan
    kind: world_scan
    start_host_ns: 7260726874251
    stop_host_ns: 7262937425035
    start_wall_ns: 1797138060726874251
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
  - label: scan_pen
    kind: object_scan
    start_host_ns: 7264937425035
    stop_host_ns: 7269246235824
    start_wall_ns: 1797138064937425035
    complete: true
    stop_reason: "duration"
    liberty_bytes: 81281
    kinect_frames_offered: 129
    kinect_frames_written: 20
    kinect_frames_dropped: 109
    stations: [13]
    files:
      - "liberty/scan_pen.txt"
      - "liberty/scan_pen.idx"
      - "kinect/scan_pen/frames.csv"
  - label: scan_box
    kind: object_scan
    start_host_ns: 7271246235824
    stop_host_ns: 7275554503425
    start_wall_ns: 1797138071246235824
    complete: true
    stop_reason: "duration"
    liberty_bytes: 81281
    kinect_frames_offered: 129
    kinect_frames_written: 20
    kinect_frames_dropped: 109
    stations: [14]
    files:
      - "liberty/scan_box.txt"
      - "liberty/scan_box.idx"
      - "kinect/scan_box/frames.csv"
  - label: t01
    kind: take
    start_host_ns: 7277554503425
    stop_host_ns: 7282562873261
    start_wall_ns: 1797138077554503425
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
    start_host_ns: 7284562873261
    stop_host_ns: 7289572577850
    start_wall_ns: 1797138084562873261
    complete: true
    stop_reason: "duration"
    liberty_bytes: 1326024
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
    start_host_ns: 7291572577850
    stop_host_ns: 7296584438795
    start_wall_ns: 1797138091572577850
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
    start_host_ns: 7298584438795
    stop_host_ns: 7316594403464
    start_wall_ns: 1797138098584438795
    complete: true
    stop_reason: "duration"
    liberty_bytes: 4154940
    kinect_frames_offered: 0
    kinect_frames_written: 0
    kinect_frames_dropped: 0
    stations: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12]
    files:
      - "liberty/rom.txt"
      - "liberty/rom.idx"
