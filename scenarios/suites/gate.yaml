# The suite cpsdiff ships (docs/suites.md): an energy regression gate for an autopilot change.
#   .venv/bin/cpsdiff check --baseline SPEC --candidate SPEC --suite scenarios/suites/gate.yaml
# Fig. 3's two missions (a 1 km straight leg and a zigzag), smoke's short hop, and findings of the paper's
# input space: the two best confirmed findings of `cpsdiff search --scenario scenarios/paper.yaml --algorithm ar
# --iterations 30 --seed 1` (built-in ArduCopter-like against PX4-like; Diff 23.45 % and 22.72 %, re-flown 3 x)
# and the first one's critical mission (`cpsdiff minimize`, 6 -> 3 items keeping 21.56 %), written by
# `cpsdiff suite DB --top 2 --minimized` with their scenario named as the file instead of inline.
# Run time on the 2-core machine (cpsdiff bench --only check): docs/suites.md.
name: gate
scenarios:                       # relative to this file's folder
  fig3: ../fig3.yaml
  smoke: ../smoke.yaml
  paper: ../paper.yaml
entries:
  - {name: fig3-horizontal, scenario: fig3, mission: horizontal}
  - {name: fig3-zigzag, scenario: fig3, mission: zigzag}
  - {name: smoke, scenario: smoke}
  - name: paper-ar1-25
    scenario: paper
    input:
      mission:
        items:
        - {command: 22, lat_deg: 40.4222, lon_deg: -86.9322, alt_m: 15.979689759369995}
        - {command: 19, lat_deg: 40.42221237201689, lon_deg: -86.93220089267618, alt_m: 10.595130538633285, param1: 3.410860770035789}
        - {command: 16, lat_deg: 40.422123216103124, lon_deg: -86.93230468300574, alt_m: 13.222910098372703, param1: 4.86795233514607}
        - {command: 19, lat_deg: 40.42228698529457, lon_deg: -86.93219751927298, alt_m: 5.645750051563089, param1: 0.5464176769179924}
        - {command: 16, lat_deg: 40.42205589539409, lon_deg: -86.93224816371456, alt_m: 17.81336831659849, param1: 0.16999983748546554}
        - {command: 21, lat_deg: 40.42205589539409, lon_deg: -86.93224816371456}
  - name: paper-ar1-25-min
    scenario: paper
    input:
      mission:
        items:
        - {command: 22, lat_deg: 40.4222, lon_deg: -86.9322, alt_m: 15.979689759369995}
        - {command: 16, lat_deg: 40.42205589539409, lon_deg: -86.93224816371456, alt_m: 17.81336831659849, param1: 0.16999983748546554}
        - {command: 21, lat_deg: 40.42205589539409, lon_deg: -86.93224816371456}
  - name: paper-ar1-22
    scenario: paper
    input:
      mission:
        items:
        - {command: 22, lat_deg: 40.4222, lon_deg: -86.9322, alt_m: 13.602593078559014}
        - {command: 16, lat_deg: 40.42239407790005, lon_deg: -86.93236774949811, alt_m: 6.779106580723562, param1: 1.05071925843511}
        - {command: 19, lat_deg: 40.42228175811512, lon_deg: -86.9322736081292, alt_m: 5.541599277512662, param1: 1.483007586765896}
        - {command: 19, lat_deg: 40.422357704624126, lon_deg: -86.93248782582371, alt_m: 5.698763733233335, param1: 0.8676181480570849}
        - {command: 16, lat_deg: 40.4223099058982, lon_deg: -86.93229272200935, alt_m: 7.105111250666762, param1: 3.2351660528433177}
        - {command: 21, lat_deg: 40.4223099058982, lon_deg: -86.93229272200935}
