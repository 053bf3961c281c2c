<?xml version="1.0"?>
<!--
  3DR IRIS+ quadcopter for JSBSim, built the way JSBSim's own F450 is built
  (brushless_dc_motor engines driving fixed-pitch propellers pitched 90 deg).

  Every figure and its source, and which ones are estimates, are in README.md
  next to this file.

  Frames (JSBSim): locations below are in the structural frame, X positive AFT,
  Y positive RIGHT, Z positive UP, metres, origin at the centre of gravity.

  Motor order (quad-X canonical = ArduCopter M1..M4 = PX4 outputs 0..3):
    engine[0] front-right CCW   engine[1] rear-left CCW
    engine[2] front-left  CW    engine[3] rear-right CW
  JSBSim sense +1 = the propeller turns positively about the thruster axis; the thruster
  axis points up (pitch 90 deg), so sense +1 = counter-clockwise seen from above.

  Inputs: fcs/esc-cmd-norm[0..3] (0..1), one per ESC; clipped and copied to
  fcs/throttle-pos-norm[i], which sets the motor voltage (maxvolts * pos).
-->
<fdm_config name="IRIS+" version="2.0" release="BETA">

  <fileheader>
    <author> cpsdiff project </author>
    <description> 3DR IRIS+ quadcopter (1282 g, 550 mm, 950 kV, APC 10x4.7 SF, 3S 5100 mAh) </description>
    <reference refID="3DR IRIS+" author="3D Robotics" title="IRIS+ Operation Manual, specifications" date="2014"/>
    <reference refID="UIUC propDB" author="Brandt, Deters, Ananda, Dantsker, Selig" title="UIUC Propeller Database, Vol. 1, APC 10x4.7 SF"/>
    <reference refID="PX4 quad_wide" author="PX4" title="src/lib/mixer/MultirotorMixer/geometries/quad_wide.toml"/>
  </fileheader>

  <metrics>
    <!-- reference values only (the aerodynamics below are written in body axes with their own areas) -->
    <wingarea unit="M2"> 0.05 </wingarea>
    <wingspan unit="M"> 0.55 </wingspan>
    <chord unit="M"> 0.10 </chord>
    <location name="AERORP" unit="M"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
    <location name="EYEPOINT" unit="M"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
    <location name="VRP" unit="M"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
  </metrics>

  <mass_balance>
    <!-- all-up weight with battery (3DR specification); inertia estimated from point masses (README) -->
    <emptywt unit="KG"> 1.282 </emptywt>
    <location name="CG" unit="M"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
    <ixx unit="KG*M2"> 0.0208 </ixx>
    <iyy unit="KG*M2"> 0.0127 </iyy>
    <izz unit="KG*M2"> 0.0324 </izz>
    <ixy unit="KG*M2"> 0 </ixy>
    <ixz unit="KG*M2"> 0 </ixz>
    <iyz unit="KG*M2"> 0 </iyz>
    <!-- optional payload at the CG (camera, gimbal...), 0 by default; the IRIS+ is rated for 400 g.
         Set inertia/pointmass-weight-lbs[0] at run time. -->
    <pointmass name="payload">
      <weight unit="LBS"> 0 </weight>
      <location unit="M"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
    </pointmass>
  </mass_balance>

  <ground_reactions>
    <!-- four leg tips, 0.07 m below the CG (estimated from the 100 mm height) -->
    <contact type="STRUCTURE" name="LEG_FRONT_RIGHT">
      <location unit="M"> <x> -0.12 </x> <y> 0.18 </y> <z> -0.07 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 1000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 18 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="LEG_REAR_LEFT">
      <location unit="M"> <x> 0.12 </x> <y> -0.15 </y> <z> -0.07 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 1000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 18 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="LEG_FRONT_LEFT">
      <location unit="M"> <x> -0.12 </x> <y> -0.18 </y> <z> -0.07 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 1000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 18 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="LEG_REAR_RIGHT">
      <location unit="M"> <x> 0.12 </x> <y> 0.15 </y> <z> -0.07 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 1000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 18 </damping_coeff>
    </contact>
    <!-- crash points, never touching in normal flight: motor bell tops and the shell top, so a
         vehicle that tips over or lands inverted rests on its airframe instead of sinking -->
    <contact type="STRUCTURE" name="MOTOR_FRONT_RIGHT">
      <location unit="M"> <x> -0.158 </x> <y> 0.255 </y> <z> 0.04 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 3000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 100 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="MOTOR_REAR_LEFT">
      <location unit="M"> <x> 0.158 </x> <y> -0.195 </y> <z> 0.04 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 3000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 100 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="MOTOR_FRONT_LEFT">
      <location unit="M"> <x> -0.158 </x> <y> -0.255 </y> <z> 0.04 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 3000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 100 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="MOTOR_REAR_RIGHT">
      <location unit="M"> <x> 0.158 </x> <y> 0.195 </y> <z> 0.04 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 3000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 100 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="SHELL_TOP">
      <location unit="M"> <x> 0 </x> <y> 0 </y> <z> 0.05 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 3000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 100 </damping_coeff>
    </contact>
  </ground_reactions>

  <propulsion>
    <!-- motor positions: PX4 quad_wide (the IRIS) shape scaled to the 550 mm diagonal -->
    <engine file="iris_plus_motor_950kv" name="M1 front right">
      <thruster file="apc_10x4.7sf">
        <location unit="M"> <x> -0.158 </x> <y> 0.255 </y> <z> 0.02 </z> </location>
        <orient unit="DEG"> <roll> 0 </roll> <pitch> 90 </pitch> <yaw> 0 </yaw> </orient>
        <sense> 1 </sense>
        <p_factor> 0 </p_factor>
      </thruster>
    </engine>
    <engine file="iris_plus_motor_950kv" name="M2 rear left">
      <thruster file="apc_10x4.7sf">
        <location unit="M"> <x> 0.158 </x> <y> -0.195 </y> <z> 0.02 </z> </location>
        <orient unit="DEG"> <roll> 0 </roll> <pitch> 90 </pitch> <yaw> 0 </yaw> </orient>
        <sense> 1 </sense>
        <p_factor> 0 </p_factor>
      </thruster>
    </engine>
    <engine file="iris_plus_motor_950kv" name="M3 front left">
      <thruster file="apc_10x4.7sf">
        <location unit="M"> <x> -0.158 </x> <y> -0.255 </y> <z> 0.02 </z> </location>
        <orient unit="DEG"> <roll> 0 </roll> <pitch> 90 </pitch> <yaw> 0 </yaw> </orient>
        <sense> -1 </sense>
        <p_factor> 0 </p_factor>
      </thruster>
    </engine>
    <engine file="iris_plus_motor_950kv" name="M4 rear right">
      <thruster file="apc_10x4.7sf">
        <location unit="M"> <x> 0.158 </x> <y> 0.195 </y> <z> 0.02 </z> </location>
        <orient unit="DEG"> <roll> 0 </roll> <pitch> 90 </pitch> <yaw> 0 </yaw> </orient>
        <sense> -1 </sense>
        <p_factor> 0 </p_factor>
      </thruster>
    </engine>
  </propulsion>

  <system name="ESC">
    <!-- the effector inputs: one normalised command per ESC -->
    <property value="0"> fcs/esc-cmd-norm[0] </property>
    <property value="0"> fcs/esc-cmd-norm[1] </property>
    <property value="0"> fcs/esc-cmd-norm[2] </property>
    <property value="0"> fcs/esc-cmd-norm[3] </property>
    <channel name="ESC">
      <actuator name="esc0">
        <input> fcs/esc-cmd-norm[0] </input>
        <clipto> <min> 0 </min> <max> 1 </max> </clipto>
        <output> fcs/throttle-pos-norm[0] </output>
      </actuator>
      <actuator name="esc1">
        <input> fcs/esc-cmd-norm[1] </input>
        <clipto> <min> 0 </min> <max> 1 </max> </clipto>
        <output> fcs/throttle-pos-norm[1] </output>
      </actuator>
      <actuator name="esc2">
        <input> fcs/esc-cmd-norm[2] </input>
        <clipto> <min> 0 </min> <max> 1 </max> </clipto>
        <output> fcs/throttle-pos-norm[2] </output>
      </actuator>
      <actuator name="esc3">
        <input> fcs/esc-cmd-norm[3] </input>
        <clipto> <min> 0 </min> <max> 1 </max> </clipto>
        <output> fcs/throttle-pos-norm[3] </output>
      </actuator>
    </channel>
  </system>

  <aerodynamics>
    <!-- sum of the four propeller speeds (rpm), used by the rotor terms -->
    <function name="aero/iris/rpm-sum">
      <sum>
        <property> propulsion/engine[0]/propeller-rpm </property>
        <property> propulsion/engine[1]/propeller-rpm </property>
        <property> propulsion/engine[2]/propeller-rpm </property>
        <property> propulsion/engine[3]/propeller-rpm </property>
      </sum>
    </function>

    <axis name="X">
      <!-- body drag, 0.5 rho CdA Vt u with CdA_x = 0.025 m^2 (estimated) -->
      <function name="aero/force/iris-body-drag-x">
        <product>
          <value> -0.134549 </value>
          <property> atmosphere/rho-slugs_ft3 </property>
          <property> velocities/vt-fps </property>
          <property> velocities/u-aero-fps </property>
        </product>
      </function>
      <!-- rotor in-plane drag, k omega v with k = 8.06428e-5 N s/m per rad/s (RotorS) -->
      <function name="aero/force/iris-rotor-drag-x">
        <product>
          <value> -5.78659e-7 </value>
          <property> aero/iris/rpm-sum </property>
          <property> velocities/u-aero-fps </property>
        </product>
      </function>
    </axis>

    <axis name="Y">
      <function name="aero/force/iris-body-drag-y">
        <product>
          <value> -0.134549 </value>
          <property> atmosphere/rho-slugs_ft3 </property>
          <property> velocities/vt-fps </property>
          <property> velocities/v-aero-fps </property>
        </product>
      </function>
      <function name="aero/force/iris-rotor-drag-y">
        <product>
          <value> -5.78659e-7 </value>
          <property> aero/iris/rpm-sum </property>
          <property> velocities/v-aero-fps </property>
        </product>
      </function>
    </axis>

    <axis name="Z">
      <!-- body drag along body z, CdA_z = 0.06 m^2 (estimated, top view) -->
      <function name="aero/force/iris-body-drag-z">
        <product>
          <value> -0.322917 </value>
          <property> atmosphere/rho-slugs_ft3 </property>
          <property> velocities/vt-fps </property>
          <property> velocities/w-aero-fps </property>
        </product>
      </function>
    </axis>

    <axis name="ROLL">
      <!-- rotor damping: dCT/dJ rho D^3 n y^2 p summed over rotors, dCT/dJ = -0.15 (UIUC table) -->
      <function name="aero/moment/iris-roll-damping">
        <product>
          <value> -8.02388e-4 </value>
          <property> atmosphere/rho-slugs_ft3 </property>
          <property> aero/iris/rpm-sum </property>
          <property> velocities/p-aero-rad_sec </property>
        </product>
      </function>
    </axis>

    <axis name="PITCH">
      <function name="aero/moment/iris-pitch-damping">
        <product>
          <value> -3.88759e-4 </value>
          <property> atmosphere/rho-slugs_ft3 </property>
          <property> aero/iris/rpm-sum </property>
          <property> velocities/q-aero-rad_sec </property>
        </product>
      </function>
    </axis>

    <axis name="YAW">
      <!-- rotor in-plane drag at the arm radius: k omega r^2 r summed over rotors -->
      <function name="aero/moment/iris-yaw-damping">
        <product>
          <value> -4.76422e-7 </value>
          <property> aero/iris/rpm-sum </property>
          <property> velocities/r-aero-rad_sec </property>
        </product>
      </function>
    </axis>
  </aerodynamics>

</fdm_config>
