<?xml version="1.0"?>
<!--
  uavoa_quad: a 1.5 kg, 450 mm (motor-to-motor diagonal) X quadrotor with 10 inch propellers.

  Frames (JSBSim): structural x aft, y right, z up (locations below); body x forward, y right,
  z down.  CG at the structural origin, so every location is also "relative to the CG".

  Rotors (PX4 quad-X order), thrust along body -z (up), arm 0.225 m at 45 deg (0.1591 m per axis):
    rotor0 front-right  CCW      rotor2 front-left  CW
    rotor1 rear-left    CCW      rotor3 rear-right  CW
  A CCW rotor's drag torque yaws the body clockwise seen from above (+body z), a CW rotor's
  counter-clockwise: the yaw moment is k_q * (T0 + T1 - T2 - T3), k_q = 0.016 m.

  The rotor thrusts, the yaw moment, the PX4-like cascade that produces them and the electrical
  power/energy are computed inside JSBSim by the <system> files under Systems/ (every frame).
  Note: external_reactions magnitudes are lbf (moments lbf*ft) whatever unit= says.
-->
<fdm_config name="uavoa_quad" version="2.0" release="BETA">
  <fileheader>
    <author>uav-oa project</author>
    <description>1.5 kg 450-class quadrotor with an in-model PX4-like velocity/attitude/rate cascade</description>
  </fileheader>

  <metrics>
    <!-- Reference values for the (tiny) body-axis drag model; no lifting surfaces. -->
    <wingarea unit="M2"> 0.04 </wingarea>
    <wingspan unit="M"> 0.45 </wingspan>
    <chord unit="M"> 0.09 </chord>
    <htailarea unit="M2"> 0.0 </htailarea>
    <htailarm unit="M"> 0.0 </htailarm>
    <vtailarea unit="M2"> 0.0 </vtailarea>
    <vtailarm unit="M"> 0.0 </vtailarm>
    <location name="AERORP" unit="M"> <x> 0.0 </x> <y> 0.0 </y> <z> 0.0 </z> </location>
    <location name="EYEPOINT" unit="M"> <x> -0.10 </x> <y> 0.0 </y> <z> 0.0 </z> </location>
    <location name="VRP" unit="M"> <x> 0.0 </x> <y> 0.0 </y> <z> 0.0 </z> </location>
  </metrics>

  <mass_balance>
    <!-- 4 x (motor + prop + ESC) ~ 0.31 kg at 0.225 m, arms, 4S 5 Ah pack and avionics in the hub. -->
    <ixx unit="KG*M2"> 0.015 </ixx>
    <iyy unit="KG*M2"> 0.015 </iyy>
    <izz unit="KG*M2"> 0.026 </izz>
    <ixy unit="KG*M2"> 0.0 </ixy>
    <ixz unit="KG*M2"> 0.0 </ixz>
    <iyz unit="KG*M2"> 0.0 </iyz>
    <emptywt unit="KG"> 1.5 </emptywt>
    <location name="CG" unit="M"> <x> 0.0 </x> <y> 0.0 </y> <z> 0.0 </z> </location>
  </mass_balance>

  <ground_reactions>
    <!-- Four landing-leg feet (contact units 0-3) 0.12 m below the CG on a 0.20 m square.  Springs and dampers are
         soft enough to integrate stably at 100-120 Hz (static compression ~4.6 mm). -->
    <contact type="STRUCTURE" name="leg_front_right">
      <location unit="M"> <x> -0.10 </x> <y> 0.10 </y> <z> -0.12 </z> </location>
      <static_friction> 0.6 </static_friction>
      <dynamic_friction> 0.45 </dynamic_friction>
      <spring_coeff unit="N/M"> 800 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 20 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="leg_rear_left">
      <location unit="M"> <x> 0.10 </x> <y> -0.10 </y> <z> -0.12 </z> </location>
      <static_friction> 0.6 </static_friction>
      <dynamic_friction> 0.45 </dynamic_friction>
      <spring_coeff unit="N/M"> 800 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 20 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="leg_front_left">
      <location unit="M"> <x> -0.10 </x> <y> -0.10 </y> <z> -0.12 </z> </location>
      <static_friction> 0.6 </static_friction>
      <dynamic_friction> 0.45 </dynamic_friction>
      <spring_coeff unit="N/M"> 800 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 20 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="leg_rear_right">
      <location unit="M"> <x> 0.10 </x> <y> 0.10 </y> <z> -0.12 </z> </location>
      <static_friction> 0.6 </static_friction>
      <dynamic_friction> 0.45 </dynamic_friction>
      <spring_coeff unit="N/M"> 800 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 20 </damping_coeff>
    </contact>
    <!-- Crash points, never touching in normal flight or landing: the motor hubs and the top of
         the hub, so that a tipped-over vehicle rests on its structure instead of sinking its CG
         into the floor.  Only the four legs (units 0-3) count as "on the ground". -->
    <contact type="STRUCTURE" name="arm_front_right">
      <location unit="M"> <x> -0.159099 </x> <y> 0.159099 </y> <z> 0.02 </z> </location>
      <static_friction> 0.6 </static_friction>
      <dynamic_friction> 0.45 </dynamic_friction>
      <spring_coeff unit="N/M"> 800 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 20 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="arm_rear_left">
      <location unit="M"> <x> 0.159099 </x> <y> -0.159099 </y> <z> 0.02 </z> </location>
      <static_friction> 0.6 </static_friction>
      <dynamic_friction> 0.45 </dynamic_friction>
      <spring_coeff unit="N/M"> 800 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 20 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="arm_front_left">
      <location unit="M"> <x> -0.159099 </x> <y> -0.159099 </y> <z> 0.02 </z> </location>
      <static_friction> 0.6 </static_friction>
      <dynamic_friction> 0.45 </dynamic_friction>
      <spring_coeff unit="N/M"> 800 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 20 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="arm_rear_right">
      <location unit="M"> <x> 0.159099 </x> <y> 0.159099 </y> <z> 0.02 </z> </location>
      <static_friction> 0.6 </static_friction>
      <dynamic_friction> 0.45 </dynamic_friction>
      <spring_coeff unit="N/M"> 800 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 20 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="top">
      <location unit="M"> <x> 0.0 </x> <y> 0.0 </y> <z> 0.08 </z> </location>
      <static_friction> 0.6 </static_friction>
      <dynamic_friction> 0.45 </dynamic_friction>
      <spring_coeff unit="N/M"> 800 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 20 </damping_coeff>
    </contact>
  </ground_reactions>

  <external_reactions>
    <!-- magnitude properties (lbf) are written by Systems/uavoa_controller.xml -->
    <force name="rotor0" frame="BODY">
      <location unit="M"> <x> -0.159099 </x> <y> 0.159099 </y> <z> 0.0 </z> </location>
      <direction> <x> 0.0 </x> <y> 0.0 </y> <z> -1.0 </z> </direction>
    </force>
    <force name="rotor1" frame="BODY">
      <location unit="M"> <x> 0.159099 </x> <y> -0.159099 </y> <z> 0.0 </z> </location>
      <direction> <x> 0.0 </x> <y> 0.0 </y> <z> -1.0 </z> </direction>
    </force>
    <force name="rotor2" frame="BODY">
      <location unit="M"> <x> -0.159099 </x> <y> -0.159099 </y> <z> 0.0 </z> </location>
      <direction> <x> 0.0 </x> <y> 0.0 </y> <z> -1.0 </z> </direction>
    </force>
    <force name="rotor3" frame="BODY">
      <location unit="M"> <x> 0.159099 </x> <y> 0.159099 </y> <z> 0.0 </z> </location>
      <direction> <x> 0.0 </x> <y> 0.0 </y> <z> -1.0 </z> </direction>
    </force>
    <!-- rotor drag torque about body z (down): positive = nose right (clockwise from above) -->
    <moment name="rotor_yaw" frame="BODY">
      <direction> <x> 0.0 </x> <y> 0.0 </y> <z> 1.0 </z> </direction>
    </moment>
  </external_reactions>

  <system file="uavoa_controller"/>
  <system file="uavoa_power"/>

  <aerodynamics>
    <!-- Mild body-axis drag, F = -(c_lin v + c_quad v|v|) per axis:
         x/y: c_lin 0.25 N/(m/s) (rotor H-force), c_quad 0.0245 N/(m/s)^2 (Cd*A ~ 0.04 m^2)
         z:   c_lin 0.30 N/(m/s),                 c_quad 0.0613 N/(m/s)^2 (Cd*A ~ 0.10 m^2)
         converted to lbf with velocities in ft/s.  Rotational damping 0.003 N*m/(rad/s). -->
    <axis name="X">
      <function name="aero/force/x-drag-lbs">
        <description>body x drag</description>
        <sum>
          <product> <value> -0.017135 </value> <property> velocities/u-aero-fps </property> </product>
          <product>
            <value> -0.000512 </value>
            <property> velocities/u-aero-fps </property>
            <abs> <property> velocities/u-aero-fps </property> </abs>
          </product>
        </sum>
      </function>
    </axis>
    <axis name="Y">
      <function name="aero/force/y-drag-lbs">
        <description>body y drag</description>
        <sum>
          <product> <value> -0.017135 </value> <property> velocities/v-aero-fps </property> </product>
          <product>
            <value> -0.000512 </value>
            <property> velocities/v-aero-fps </property>
            <abs> <property> velocities/v-aero-fps </property> </abs>
          </product>
        </sum>
      </function>
    </axis>
    <axis name="Z">
      <function name="aero/force/z-drag-lbs">
        <description>body z drag</description>
        <sum>
          <product> <value> -0.020556 </value> <property> velocities/w-aero-fps </property> </product>
          <product>
            <value> -0.001280 </value>
            <property> velocities/w-aero-fps </property>
            <abs> <property> velocities/w-aero-fps </property> </abs>
          </product>
        </sum>
      </function>
    </axis>
    <axis name="ROLL">
      <function name="aero/moment/roll-damping-lbsft">
        <description>roll damping</description>
        <product> <value> -0.0022127 </value> <property> velocities/p-aero-rad_sec </property> </product>
      </function>
    </axis>
    <axis name="PITCH">
      <function name="aero/moment/pitch-damping-lbsft">
        <description>pitch damping</description>
        <product> <value> -0.0022127 </value> <property> velocities/q-aero-rad_sec </property> </product>
      </function>
    </axis>
    <axis name="YAW">
      <function name="aero/moment/yaw-damping-lbsft">
        <description>yaw damping</description>
        <product> <value> -0.0022127 </value> <property> velocities/r-aero-rad_sec </property> </product>
      </function>
    </axis>
  </aerodynamics>
</fdm_config>
