<?xml version="1.0"?>
<!--
  PX4-like multicopter cascade, run by JSBSim every integration step (the Python side only writes the
  setpoints once per decision step and calls FGFDMExec::Run()).

    velocity setpoint (heading-aligned level frame: forward, right, down; = MAV_FRAME_BODY_NED)
      -> velocity PI (anti-windup)            -> acceleration setpoint (m/s^2, clamped)
      -> thrust-vector geometry               -> roll/pitch setpoints (tilt-limited) + collective
      -> attitude P (+ Euler-rate feed-forward of the yaw-rate command) -> body-rate setpoints
      -> body-rate PID x inertia              -> roll/pitch/yaw torques (N*m, clamped)
      -> quad-X mixer                         -> four rotor thrust commands (0..T_max, 0 when disarmed)
      -> first-order motor lag (30 ms)        -> external_reactions (lbf) + rotor-drag yaw moment (lbf*ft)

  Outputs: fcs/rotorN-thrust-n (N), fcs/on-ground, and every intermediate signal under fcs/.
  On ground contact (any leg) the tilt setpoint is level and the horizontal velocity integrators
  reset, and the body-rate integrators reset (PX4's landed handling); take-off is a climb command.

  Gains: velocity xy P 1.8 1/s, I 0.4 1/s^2 (|a| <= 5 m/s^2); velocity z P 4.0, I 2.0
  (g - a_down in [2.5, 19] m/s^2); attitude P 6.0 1/s; body rates P 16 1/s, I 8 1/s^2 (roll, pitch),
  P 8, I 2 (yaw), outputs are angular accelerations x inertia; rate setpoints <= 3.8 rad/s (p, q),
  2.6 rad/s (r); torques <= 0.8 N*m (roll, pitch), 0.1 N*m (yaw).
  JSBSim puts declared properties back to their declared values on reset_to_initial_conditions:
  dynamics.py writes its inputs again after every reset.

  Inputs (written by sim/dynamics.py; declared here so that they exist and can be read back):
    fcs/cmd-forward-mps, fcs/cmd-right-mps, fcs/cmd-down-mps   velocity setpoint, m/s
    fcs/cmd-yawrate-rps                                         yaw rate, rad/s, + = clockwise from above
    fcs/armed                                                   1 armed, 0 disarmed (all thrusts 0,
                                                                integrators reset)
    fcs/tilt-max-rad                                            tilt limit of the roll/pitch setpoints
    fcs/gravity-mps2                                            gravity used by the thrust feed-forward
                                                                (dynamics.py writes JSBSim's effective g)
  Rotor geometry (see uavoa_quad.xml): d = 0.159099 m per axis, k_q = 0.016 m, T_max = 8 N.
    roll  L = d ( -T0 + T1 + T2 - T3)     pitch M = d (T0 - T1 + T2 - T3)     yaw N = k_q (T0 + T1 - T2 - T3)
    inverse: T_i = F/4 + sL_i L/(4d) + sM_i M/(4d) + sN_i N/(4 k_q);  1/(4d) = 1.571348, 1/(4 k_q) = 15.625
-->
<system name="uavoa-controller">

  <property value="0.0"> fcs/cmd-forward-mps </property>
  <property value="0.0"> fcs/cmd-right-mps </property>
  <property value="0.0"> fcs/cmd-down-mps </property>
  <property value="0.0"> fcs/cmd-yawrate-rps </property>
  <property value="1.0"> fcs/armed </property>
  <property value="0.436332"> fcs/tilt-max-rad </property>
  <property value="9.80665"> fcs/gravity-mps2 </property>

  <!-- ================================================================ state in SI units -->
  <channel name="estimates">
    <fcs_function name="fcs/v-forward-mps">
      <function>
        <product>
          <value> 0.3048 </value>
          <sum>
            <product> <property> velocities/v-north-fps </property> <cos> <property> attitude/psi-rad </property> </cos> </product>
            <product> <property> velocities/v-east-fps </property> <sin> <property> attitude/psi-rad </property> </sin> </product>
          </sum>
        </product>
      </function>
    </fcs_function>

    <fcs_function name="fcs/v-right-mps">
      <function>
        <product>
          <value> 0.3048 </value>
          <difference>
            <product> <property> velocities/v-east-fps </property> <cos> <property> attitude/psi-rad </property> </cos> </product>
            <product> <property> velocities/v-north-fps </property> <sin> <property> attitude/psi-rad </property> </sin> </product>
          </difference>
        </product>
      </function>
    </fcs_function>

    <pure_gain name="fcs/v-down-mps">
      <input> velocities/v-down-fps </input>
      <gain> 0.3048 </gain>
    </pure_gain>

    <!-- 1 when any landing leg touches the floor -->
    <switch name="fcs/on-ground">
      <default value="0"/>
      <test logic="OR" value="1">
        contact/unit[0]/WOW gt 0.5
        contact/unit[1]/WOW gt 0.5
        contact/unit[2]/WOW gt 0.5
        contact/unit[3]/WOW gt 0.5
      </test>
    </switch>
  </channel>

  <!-- ================================================================ velocity loop (PI) -->
  <channel name="velocity-control">
    <summer name="fcs/vel-err-forward">
      <input> fcs/cmd-forward-mps </input>
      <input> -fcs/v-forward-mps </input>
    </summer>
    <summer name="fcs/vel-err-right">
      <input> fcs/cmd-right-mps </input>
      <input> -fcs/v-right-mps </input>
    </summer>
    <summer name="fcs/vel-err-down">
      <input> fcs/cmd-down-mps </input>
      <input> -fcs/v-down-mps </input>
    </summer>

    <!-- Integrator triggers: -1 resets (disarmed; horizontal ones also on ground contact, as PX4
         does), 1 holds (output saturated in the error's direction: anti-windup), 0 integrates.
         They read last frame's PI outputs. -->
    <fcs_function name="fcs/vel-int-trigger-forward">
      <function>
        <ifthen>
          <or>
            <lt> <property> fcs/armed </property> <value> 0.5 </value> </lt>
            <gt> <property> fcs/on-ground </property> <value> 0.5 </value> </gt>
          </or>
          <value> -1 </value>
          <ifthen>
            <and>
              <ge> <abs> <property> fcs/acc-cmd-forward </property> </abs> <value> 4.999 </value> </ge>
              <gt> <product> <property> fcs/acc-cmd-forward </property> <property> fcs/vel-err-forward </property> </product> <value> 0 </value> </gt>
            </and>
            <value> 1 </value>
            <value> 0 </value>
          </ifthen>
        </ifthen>
      </function>
    </fcs_function>
    <fcs_function name="fcs/vel-int-trigger-right">
      <function>
        <ifthen>
          <or>
            <lt> <property> fcs/armed </property> <value> 0.5 </value> </lt>
            <gt> <property> fcs/on-ground </property> <value> 0.5 </value> </gt>
          </or>
          <value> -1 </value>
          <ifthen>
            <and>
              <ge> <abs> <property> fcs/acc-cmd-right </property> </abs> <value> 4.999 </value> </ge>
              <gt> <product> <property> fcs/acc-cmd-right </property> <property> fcs/vel-err-right </property> </product> <value> 0 </value> </gt>
            </and>
            <value> 1 </value>
            <value> 0 </value>
          </ifthen>
        </ifthen>
      </function>
    </fcs_function>
    <!-- vertical: a_down is clipped to [g - 19, g - 2.5]; hold when pushing further into a limit -->
    <fcs_function name="fcs/vel-int-trigger-down">
      <function>
        <ifthen>
          <lt> <property> fcs/armed </property> <value> 0.5 </value> </lt>
          <value> -1 </value>
          <ifthen>
            <or>
              <and>
                <ge> <property> fcs/acc-cmd-down </property> <difference> <property> fcs/gravity-mps2 </property> <value> 2.501 </value> </difference> </ge>
                <gt> <property> fcs/vel-err-down </property> <value> 0 </value> </gt>
              </and>
              <and>
                <le> <property> fcs/acc-cmd-down </property> <difference> <property> fcs/gravity-mps2 </property> <value> 18.999 </value> </difference> </le>
                <lt> <property> fcs/vel-err-down </property> <value> 0 </value> </lt>
              </and>
            </or>
            <value> 1 </value>
            <value> 0 </value>
          </ifthen>
        </ifthen>
      </function>
    </fcs_function>

    <pid name="fcs/acc-cmd-forward">
      <input> fcs/vel-err-forward </input>
      <kp> 1.8 </kp>
      <ki type="trap"> 0.4 </ki>
      <trigger> fcs/vel-int-trigger-forward </trigger>
      <clipto> <min> -5.0 </min> <max> 5.0 </max> </clipto>
    </pid>
    <pid name="fcs/acc-cmd-right">
      <input> fcs/vel-err-right </input>
      <kp> 1.8 </kp>
      <ki type="trap"> 0.4 </ki>
      <trigger> fcs/vel-int-trigger-right </trigger>
      <clipto> <min> -5.0 </min> <max> 5.0 </max> </clipto>
    </pid>
    <pid name="fcs/acc-cmd-down">
      <input> fcs/vel-err-down </input>
      <kp> 4.0 </kp>
      <ki type="trap"> 2.0 </ki>
      <trigger> fcs/vel-int-trigger-down </trigger>
      <clipto> <min> -9.2 </min> <max> 7.3 </max> </clipto>
    </pid>

    <!-- specific thrust along the vertical, A = g - a_down (m/s^2) -->
    <fcs_function name="fcs/spec-thrust-vertical-mps2">
      <function>
        <difference>
          <property> fcs/gravity-mps2 </property>
          <property> fcs/acc-cmd-down </property>
        </difference>
      </function>
      <clipto> <min> 2.5 </min> <max> 19.0 </max> </clipto>
    </fcs_function>

    <!-- thrust vector: tan(pitch) = -a_f / A, tan(roll) = a_r cos(pitch) / A -->
    <!-- On the floor the tilt setpoint is level (PX4 zeroes the horizontal thrust on ground contact) -->
    <fcs_function name="fcs/pitch-sp-rad">
      <function>
        <product>
          <difference> <value> 1.0 </value> <property> fcs/on-ground </property> </difference>
          <atan2>
            <product> <value> -1.0 </value> <property> fcs/acc-cmd-forward </property> </product>
            <property> fcs/spec-thrust-vertical-mps2 </property>
          </atan2>
        </product>
      </function>
      <clipto> <min> -fcs/tilt-max-rad </min> <max> fcs/tilt-max-rad </max> </clipto>
    </fcs_function>
    <fcs_function name="fcs/roll-sp-rad">
      <function>
        <product>
          <difference> <value> 1.0 </value> <property> fcs/on-ground </property> </difference>
          <atan2>
            <product> <property> fcs/acc-cmd-right </property> <cos> <property> fcs/pitch-sp-rad </property> </cos> </product>
            <property> fcs/spec-thrust-vertical-mps2 </property>
          </atan2>
        </product>
      </function>
      <clipto> <min> -fcs/tilt-max-rad </min> <max> fcs/tilt-max-rad </max> </clipto>
    </fcs_function>

    <!-- collective thrust F = m A / (cos(roll) cos(pitch)), N (tilt compensation floored at 0.5) -->
    <fcs_function name="fcs/collective-thrust-n">
      <function>
        <quotient>
          <product>
            <property> inertia/mass-slugs </property>
            <value> 14.593903 </value>
            <property> fcs/spec-thrust-vertical-mps2 </property>
          </product>
          <max>
            <value> 0.5 </value>
            <product> <cos> <property> attitude/phi-rad </property> </cos> <cos> <property> attitude/theta-rad </property> </cos> </product>
          </max>
        </quotient>
      </function>
    </fcs_function>
  </channel>

  <!-- ================================================================ attitude loop (P) -->
  <!-- body-rate setpoints = attitude P on roll/pitch + the yaw-rate command, mapped through the
       Euler-rate -> body-rate kinematics:  p = phidot - sin(theta) psidot,
       q = cos(phi) thetadot + sin(phi) cos(theta) psidot,  r = -sin(phi) thetadot + cos(phi) cos(theta) psidot -->
  <channel name="attitude-control">
    <fcs_function name="fcs/roll-rate-dem-rps">
      <function>
        <product> <value> 6.0 </value> <difference> <property> fcs/roll-sp-rad </property> <property> attitude/phi-rad </property> </difference> </product>
      </function>
    </fcs_function>
    <fcs_function name="fcs/pitch-rate-dem-rps">
      <function>
        <product> <value> 6.0 </value> <difference> <property> fcs/pitch-sp-rad </property> <property> attitude/theta-rad </property> </difference> </product>
      </function>
    </fcs_function>

    <fcs_function name="fcs/p-sp-rps">
      <function>
        <difference>
          <property> fcs/roll-rate-dem-rps </property>
          <product> <sin> <property> attitude/theta-rad </property> </sin> <property> fcs/cmd-yawrate-rps </property> </product>
        </difference>
      </function>
      <clipto> <min> -3.8 </min> <max> 3.8 </max> </clipto>
    </fcs_function>
    <fcs_function name="fcs/q-sp-rps">
      <function>
        <sum>
          <product> <cos> <property> attitude/phi-rad </property> </cos> <property> fcs/pitch-rate-dem-rps </property> </product>
          <product>
            <sin> <property> attitude/phi-rad </property> </sin>
            <cos> <property> attitude/theta-rad </property> </cos>
            <property> fcs/cmd-yawrate-rps </property>
          </product>
        </sum>
      </function>
      <clipto> <min> -3.8 </min> <max> 3.8 </max> </clipto>
    </fcs_function>
    <fcs_function name="fcs/r-sp-rps">
      <function>
        <difference>
          <product>
            <cos> <property> attitude/phi-rad </property> </cos>
            <cos> <property> attitude/theta-rad </property> </cos>
            <property> fcs/cmd-yawrate-rps </property>
          </product>
          <product> <sin> <property> attitude/phi-rad </property> </sin> <property> fcs/pitch-rate-dem-rps </property> </product>
        </difference>
      </function>
      <clipto> <min> -2.6 </min> <max> 2.6 </max> </clipto>
    </fcs_function>
  </channel>

  <!-- ================================================================ rate loop (PID) -->
  <channel name="rate-control">
    <!-- rate integrators reset while disarmed or touching the floor (as PX4 does when landed) -->
    <switch name="fcs/rate-int-trigger">
      <default value="0"/>
      <test logic="OR" value="-1">
        fcs/armed lt 0.5
        fcs/on-ground gt 0.5
      </test>
    </switch>

    <summer name="fcs/rate-err-p">
      <input> fcs/p-sp-rps </input>
      <input> -velocities/p-rad_sec </input>
    </summer>
    <summer name="fcs/rate-err-q">
      <input> fcs/q-sp-rps </input>
      <input> -velocities/q-rad_sec </input>
    </summer>
    <summer name="fcs/rate-err-r">
      <input> fcs/r-sp-rps </input>
      <input> -velocities/r-rad_sec </input>
    </summer>

    <!-- outputs are angular-acceleration demands (rad/s^2); D acts on the measured rate -->
    <pid name="fcs/ang-acc-cmd-p">
      <input> fcs/rate-err-p </input>
      <kp> 16.0 </kp>
      <ki type="trap"> 8.0 </ki>
      <kd> 0.0 </kd>
      <trigger> fcs/rate-int-trigger </trigger>
      <clipto> <min> -60 </min> <max> 60 </max> </clipto>
    </pid>
    <pid name="fcs/ang-acc-cmd-q">
      <input> fcs/rate-err-q </input>
      <kp> 16.0 </kp>
      <ki type="trap"> 8.0 </ki>
      <kd> 0.0 </kd>
      <trigger> fcs/rate-int-trigger </trigger>
      <clipto> <min> -60 </min> <max> 60 </max> </clipto>
    </pid>
    <pid name="fcs/ang-acc-cmd-r">
      <input> fcs/rate-err-r </input>
      <kp> 8.0 </kp>
      <ki type="trap"> 2.0 </ki>
      <trigger> fcs/rate-int-trigger </trigger>
      <clipto> <min> -20 </min> <max> 20 </max> </clipto>
    </pid>

    <!-- torques, N*m (inertia from the mass model, slug*ft^2 -> kg*m^2) -->
    <fcs_function name="fcs/torque-roll-nm">
      <function>
        <product> <property> fcs/ang-acc-cmd-p </property> <property> inertia/ixx-slugs_ft2 </property> <value> 1.355818 </value> </product>
      </function>
      <clipto> <min> -0.8 </min> <max> 0.8 </max> </clipto>
    </fcs_function>
    <fcs_function name="fcs/torque-pitch-nm">
      <function>
        <product> <property> fcs/ang-acc-cmd-q </property> <property> inertia/iyy-slugs_ft2 </property> <value> 1.355818 </value> </product>
      </function>
      <clipto> <min> -0.8 </min> <max> 0.8 </max> </clipto>
    </fcs_function>
    <fcs_function name="fcs/torque-yaw-nm">
      <function>
        <product> <property> fcs/ang-acc-cmd-r </property> <property> inertia/izz-slugs_ft2 </property> <value> 1.355818 </value> </product>
      </function>
      <clipto> <min> -0.1 </min> <max> 0.1 </max> </clipto>
    </fcs_function>
  </channel>

  <!-- ================================================================ mixer and motors -->
  <channel name="mixer">
    <fcs_function name="fcs/rotor0-cmd-n">
      <function>
        <product>
          <property> fcs/armed </property>
          <sum>
            <product> <value> 0.25 </value> <property> fcs/collective-thrust-n </property> </product>
            <product> <value> -1.571348 </value> <property> fcs/torque-roll-nm </property> </product>
            <product> <value> 1.571348 </value> <property> fcs/torque-pitch-nm </property> </product>
            <product> <value> 15.625 </value> <property> fcs/torque-yaw-nm </property> </product>
          </sum>
        </product>
      </function>
      <clipto> <min> 0.0 </min> <max> 8.0 </max> </clipto>
    </fcs_function>
    <fcs_function name="fcs/rotor1-cmd-n">
      <function>
        <product>
          <property> fcs/armed </property>
          <sum>
            <product> <value> 0.25 </value> <property> fcs/collective-thrust-n </property> </product>
            <product> <value> 1.571348 </value> <property> fcs/torque-roll-nm </property> </product>
            <product> <value> -1.571348 </value> <property> fcs/torque-pitch-nm </property> </product>
            <product> <value> 15.625 </value> <property> fcs/torque-yaw-nm </property> </product>
          </sum>
        </product>
      </function>
      <clipto> <min> 0.0 </min> <max> 8.0 </max> </clipto>
    </fcs_function>
    <fcs_function name="fcs/rotor2-cmd-n">
      <function>
        <product>
          <property> fcs/armed </property>
          <sum>
            <product> <value> 0.25 </value> <property> fcs/collective-thrust-n </property> </product>
            <product> <value> 1.571348 </value> <property> fcs/torque-roll-nm </property> </product>
            <product> <value> 1.571348 </value> <property> fcs/torque-pitch-nm </property> </product>
            <product> <value> -15.625 </value> <property> fcs/torque-yaw-nm </property> </product>
          </sum>
        </product>
      </function>
      <clipto> <min> 0.0 </min> <max> 8.0 </max> </clipto>
    </fcs_function>
    <fcs_function name="fcs/rotor3-cmd-n">
      <function>
        <product>
          <property> fcs/armed </property>
          <sum>
            <product> <value> 0.25 </value> <property> fcs/collective-thrust-n </property> </product>
            <product> <value> -1.571348 </value> <property> fcs/torque-roll-nm </property> </product>
            <product> <value> -1.571348 </value> <property> fcs/torque-pitch-nm </property> </product>
            <product> <value> -15.625 </value> <property> fcs/torque-yaw-nm </property> </product>
          </sum>
        </product>
      </function>
      <clipto> <min> 0.0 </min> <max> 8.0 </max> </clipto>
    </fcs_function>

    <!-- Motor + rotor spin-up: first-order lag, tau = 30 ms, written as an integrator of
         (command - thrust) so that a reset can start it at hover thrust through
         fcs/rotorN-thrust-n/initial-integrator-value (forward Euler; stable for dt < 60 ms). -->
    <summer name="fcs/rotor0-lag-err-n">
      <input> fcs/rotor0-cmd-n </input>
      <input> -fcs/rotor0-thrust-n </input>
    </summer>
    <pid name="fcs/rotor0-thrust-n">
      <input> fcs/rotor0-lag-err-n </input>
      <ki type="rect"> 33.333333 </ki>
      <clipto> <min> 0.0 </min> <max> 8.0 </max> </clipto>
    </pid>
    <summer name="fcs/rotor1-lag-err-n">
      <input> fcs/rotor1-cmd-n </input>
      <input> -fcs/rotor1-thrust-n </input>
    </summer>
    <pid name="fcs/rotor1-thrust-n">
      <input> fcs/rotor1-lag-err-n </input>
      <ki type="rect"> 33.333333 </ki>
      <clipto> <min> 0.0 </min> <max> 8.0 </max> </clipto>
    </pid>
    <summer name="fcs/rotor2-lag-err-n">
      <input> fcs/rotor2-cmd-n </input>
      <input> -fcs/rotor2-thrust-n </input>
    </summer>
    <pid name="fcs/rotor2-thrust-n">
      <input> fcs/rotor2-lag-err-n </input>
      <ki type="rect"> 33.333333 </ki>
      <clipto> <min> 0.0 </min> <max> 8.0 </max> </clipto>
    </pid>
    <summer name="fcs/rotor3-lag-err-n">
      <input> fcs/rotor3-cmd-n </input>
      <input> -fcs/rotor3-thrust-n </input>
    </summer>
    <pid name="fcs/rotor3-thrust-n">
      <input> fcs/rotor3-lag-err-n </input>
      <ki type="rect"> 33.333333 </ki>
      <clipto> <min> 0.0 </min> <max> 8.0 </max> </clipto>
    </pid>

    <!-- N -> lbf into the external forces -->
    <pure_gain name="fcs/rotor0-thrust-lbf">
      <input> fcs/rotor0-thrust-n </input> <gain> 0.2248089 </gain>
      <output> external_reactions/rotor0/magnitude </output>
    </pure_gain>
    <pure_gain name="fcs/rotor1-thrust-lbf">
      <input> fcs/rotor1-thrust-n </input> <gain> 0.2248089 </gain>
      <output> external_reactions/rotor1/magnitude </output>
    </pure_gain>
    <pure_gain name="fcs/rotor2-thrust-lbf">
      <input> fcs/rotor2-thrust-n </input> <gain> 0.2248089 </gain>
      <output> external_reactions/rotor2/magnitude </output>
    </pure_gain>
    <pure_gain name="fcs/rotor3-thrust-lbf">
      <input> fcs/rotor3-thrust-n </input> <gain> 0.2248089 </gain>
      <output> external_reactions/rotor3/magnitude </output>
    </pure_gain>

    <!-- rotor drag torque from the actual (lagged) thrusts: N = k_q (T0 + T1 - T2 - T3), lbf*ft -->
    <fcs_function name="fcs/yaw-moment-lbsft">
      <function>
        <product>
          <value> 0.01180099 </value>  <!-- 0.016 m * 0.7375621 (N*m -> lbf*ft) -->
          <difference>
            <sum> <property> fcs/rotor0-thrust-n </property> <property> fcs/rotor1-thrust-n </property> </sum>
            <sum> <property> fcs/rotor2-thrust-n </property> <property> fcs/rotor3-thrust-n </property> </sum>
          </difference>
        </product>
      </function>
      <output> external_reactions/rotor_yaw/magnitude-lbsft </output>
    </fcs_function>
  </channel>
</system>
