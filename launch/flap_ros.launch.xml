<!--
  flap_ros on a full ROS 2 (Jazzy) install: the same six nodes that `flap-ros sim` starts (the visualizer included), each its
  own process, in lockstep per wing stroke, recorded into an MCAP bag directory.

    ros2 launch flap_ros flap_ros.launch.xml scenario:=kick_wx bag:=runs/kick_wx

  The nodes use your own DDS set-up when FASTDDS_DEFAULT_PROFILES_FILE is set; otherwise each node
  applies flap_ros' localhost-only profile (config/dds/localhost_fastdds.xml) before rclpy.init.
  Physics waits (start_barrier) until every endpoint of the topic contract (msg_docs/) is in the graph (haltere,
  controller and gust_injector take the same barrier: their first publication waits for its readers to match),
  runs the scenario and exits; the recorder then closes the bag and exits, which ends the launch.
  tests/ros/test_launch_file.py checks that every executable named here is in setup.py and that the
  barrier matches flap_ros.ros.sim.barrier_entries().
-->
<launch>
  <arg name="scenario" default="gust_1cos" description="shipped scenario name or path to a scenario YAML"/>
  <arg name="strokes" default="0" description="run length in strokes (0: the scenario's)"/>
  <arg name="seed" default="-1" description="seed of every random stream (-1: the scenario's)"/>
  <arg name="bag" default="" description="bag directory to create ('': flap_ros_SCENARIO_DATE-TIME)"/>
  <arg name="samples_per_stroke" default="10" description="state samples per stroke"/>
  <arg name="command_timeout_s" default="2.0" description="lockstep timeout per stroke (wall s)"/>
  <arg name="marker_scale" default="1.0" description="visualizer: body-fixed geometry drawn this many times its size"/>

  <node pkg="flap_ros" exec="recorder" name="recorder" output="screen" on_exit="shutdown">
    <param name="use_sim_time" value="true"/>
    <param name="scenario" value="$(var scenario)"/>
    <param name="seed" value="$(var seed)"/>
    <param name="bag" value="$(var bag)"/>
  </node>

  <node pkg="flap_ros" exec="visualizer" name="visualizer" output="screen">
    <param name="use_sim_time" value="true"/>
    <param name="marker_scale" value="$(var marker_scale)"/>
  </node>

  <node pkg="flap_ros" exec="haltere" name="haltere" output="screen">
    <param name="use_sim_time" value="true"/>
    <param name="scenario" value="$(var scenario)"/>
    <param name="seed" value="$(var seed)"/>
    <param name="start_barrier" value-sep=";" value="/clock:1:2;flap/state:1:3;flap/wing_joints:1:2;flap/aero_wrench:1:2;flap/aero_wrench/left:1:1;flap/aero_wrench/right:1:1;flap/stroke_power:1:1;flap/wing_command:1:2;flap/wing_command/unlimited:1:1;flap/haltere:1:2;flap/vision:1:2;flap/inject/velocity_kick:0:2;flap/inject/wind:0:2;flap/inject/wrench:0:2;flap/perturbation/velocity_kick:1:2;flap/perturbation/wind:1:2;flap/perturbation/wrench:1:2;flap/perturbation/horizon:1:2;flap/applied/velocity_kick:1:2;flap/applied/wind:1:2;flap/applied/wrench:1:2;flap/diagnostics:4:3;flap/markers:1:1"/>
  </node>

  <node pkg="flap_ros" exec="controller" name="controller" output="screen">
    <param name="use_sim_time" value="true"/>
    <param name="scenario" value="$(var scenario)"/>
    <param name="start_barrier" value-sep=";" value="/clock:1:2;flap/state:1:3;flap/wing_joints:1:2;flap/aero_wrench:1:2;flap/aero_wrench/left:1:1;flap/aero_wrench/right:1:1;flap/stroke_power:1:1;flap/wing_command:1:2;flap/wing_command/unlimited:1:1;flap/haltere:1:2;flap/vision:1:2;flap/inject/velocity_kick:0:2;flap/inject/wind:0:2;flap/inject/wrench:0:2;flap/perturbation/velocity_kick:1:2;flap/perturbation/wind:1:2;flap/perturbation/wrench:1:2;flap/perturbation/horizon:1:2;flap/applied/velocity_kick:1:2;flap/applied/wind:1:2;flap/applied/wrench:1:2;flap/diagnostics:4:3;flap/markers:1:1"/>
  </node>

  <node pkg="flap_ros" exec="gust_injector" name="gust_injector" output="screen">
    <param name="use_sim_time" value="true"/>
    <param name="scenario" value="$(var scenario)"/>
    <param name="seed" value="$(var seed)"/>
    <param name="start_barrier" value-sep=";" value="/clock:1:2;flap/state:1:3;flap/wing_joints:1:2;flap/aero_wrench:1:2;flap/aero_wrench/left:1:1;flap/aero_wrench/right:1:1;flap/stroke_power:1:1;flap/wing_command:1:2;flap/wing_command/unlimited:1:1;flap/haltere:1:2;flap/vision:1:2;flap/inject/velocity_kick:0:2;flap/inject/wind:0:2;flap/inject/wrench:0:2;flap/perturbation/velocity_kick:1:2;flap/perturbation/wind:1:2;flap/perturbation/wrench:1:2;flap/perturbation/horizon:1:2;flap/applied/velocity_kick:1:2;flap/applied/wind:1:2;flap/applied/wrench:1:2;flap/diagnostics:4:3;flap/markers:1:1"/>
  </node>

  <node pkg="flap_ros" exec="physics" name="physics" output="screen">
    <param name="use_sim_time" value="true"/>
    <param name="scenario" value="$(var scenario)"/>
    <param name="seed" value="$(var seed)"/>
    <param name="strokes" value="$(var strokes)"/>
    <param name="samples_per_stroke" value="$(var samples_per_stroke)"/>
    <param name="command_timeout_s" value="$(var command_timeout_s)"/>
    <param name="start_barrier" value-sep=";" value="/clock:1:2;flap/state:1:3;flap/wing_joints:1:2;flap/aero_wrench:1:2;flap/aero_wrench/left:1:1;flap/aero_wrench/right:1:1;flap/stroke_power:1:1;flap/wing_command:1:2;flap/wing_command/unlimited:1:1;flap/haltere:1:2;flap/vision:1:2;flap/inject/velocity_kick:0:2;flap/inject/wind:0:2;flap/inject/wrench:0:2;flap/perturbation/velocity_kick:1:2;flap/perturbation/wind:1:2;flap/perturbation/wrench:1:2;flap/perturbation/horizon:1:2;flap/applied/velocity_kick:1:2;flap/applied/wind:1:2;flap/applied/wrench:1:2;flap/diagnostics:4:3;flap/markers:1:1"/>
  </node>
</launch>
