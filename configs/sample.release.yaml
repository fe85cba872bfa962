# Release metadata of configs/sample.yaml for `closecap publish` (docs/publish.md); every key is optional.
title: closecap sample database
description: >-
  Simulated sessions of close hand-object interactions (opening a bottle, drawing with a pen, carrying objects),
  as a Polhemus LIBERTY and a Kinect record them, processed by closecap (the method of Sandilands, Choi & Komura,
  MIG 2012). A small complete database for trying the tools and the viewer.
license: CC-BY-4.0
authors:
  - name: The closecap project
keywords: [motion capture, hand-object interaction, magnetic tracking, RGB-D, sample]
