# The CPSDIFF paper's evaluation set-up (section 6.2) on the real autopilots: real ArduCopter
# against real PX4 SITL, six-command missions, searched for the largest difference in battery
# consumption. The same input space as scenarios/paper.yaml; only the controllers differ.
#
# The SPEC paths are relative to this file, as every path in a scenario is: they are the shared
# builds next to the repository (../shared/autopilots, see its README), whatever folder cpsdiff runs
# in. Give your own builds on the command line (paths relative to where you type them):
#   .venv/bin/cpsdiff search --scenario scenarios/paper-real.yaml --a arducopter:PATH --b px4:PATH ...
#   make ar REAL=1 AC=PATH PX4=PATH
# A real run is not bit-reproducible: the best findings are flown again (search.confirm) and
# ranked by their re-flown mean.
#   * first item TAKEOFF, last item LAND, the four in between any mix of WAYPOINT and LOITER_TIME;
#   * positions inside the fence below, relative altitude 5..20 m;
#   * WAYPOINT hold / LOITER_TIME time 0..5 s;
#   * no wind.
# Home: the paper gives a fence, not a home. We fix one home at the centre of the fence
# (40.4222, -86.9322), ground 180 m AMSL (the site's elevation, roughly).
name: paper-real
seed: 1

home: {lat: 40.4222, lon: -86.9322, alt: 180.0}

controllers:
  a: arducopter:../../shared/autopilots/arducopter-master/bin/arducopter
  b: px4:../../shared/autopilots/px4-main

energy:                       # the paper's model (these are also the defaults)
  capacity_mah: 5100
  current_at_full_a: 50
  pwm_min: 1000
  pwm_max: 2000
  motors: 4

fence:
  # The paper calls this fence "500 m wide", but these ranges span about 45 m north-south by
  # 50 m east-west. We follow the ranges.
  lat_deg: [40.4220, 40.4224]
  lon_deg: [-86.9325, -86.9319]
  alt_m: [5, 20]              # metres above home

space:
  grammar:
    kind: fixed
    positions:
      - [TAKEOFF]
      - [WAYPOINT, LOITER_TIME]
      - [WAYPOINT, LOITER_TIME]
      - [WAYPOINT, LOITER_TIME]
      - [WAYPOINT, LOITER_TIME]
      - [LAND]
  delay_s: [0, 5]

search:
  algorithm: random
  iterations: 100
  ar: {k: 30, w1: 0.5, w2: 0.5}
  hcrr: {restarts: 10, climb: 9, step: 0.05}     # 10 x (1 start + 9 steps) = 100 evaluations
  confirm: {top_k: 3, repeats: 3}
  workers: 2
