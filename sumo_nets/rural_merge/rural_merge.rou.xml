<?xml version="1.0" encoding="UTF-8"?>
<!-- rural_merge demand at scale 1: 1500 veh/h on the expressway, 450 veh/h from the on-ramp; the scale option of sumo multiplies both. -->
<routes xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/routes_file.xsd">
    <vTypeDistribution id="background">
        <vType id="car" probability="0.80" vClass="passenger" length="4.5" width="1.8" height="1.5" minGap="2.5" minGapLat="1.0" maxSpeed="50" accel="2.6" decel="4.5" emergencyDecel="9" sigma="0.5" tau="1.0" speedFactor="normc(1.0,0.1,0.7,1.3)" color="0.8,0.8,0.8"/>
        <vType id="truck" probability="0.12" vClass="truck" length="16.5" width="2.55" height="4.0" minGap="3.0" maxSpeed="25" accel="1.0" decel="4.0" emergencyDecel="7" sigma="0.4" tau="1.2" speedFactor="normc(1.0,0.05,0.9,1.1)" color="0.2,0.3,0.6"/>
        <vType id="bus" probability="0.03" vClass="bus" length="12.0" width="2.55" height="3.4" minGap="3.0" maxSpeed="27.78" accel="1.2" decel="4.0" emergencyDecel="7" sigma="0.4" tau="1.2" speedFactor="normc(1.0,0.05,0.9,1.1)" color="0.9,0.6,0.1"/>
        <vType id="motorcycle" probability="0.05" vClass="motorcycle" length="2.2" width="0.9" height="1.4" minGap="2.0" minGapLat="1.8" maxSpeed="50" accel="4.5" decel="7.0" emergencyDecel="10" sigma="0.5" tau="1.0" speedFactor="normc(1.05,0.1,0.8,1.4)" color="0.7,0.1,0.1"/>
    </vTypeDistribution>
    <route id="mainline" edges="main_s main_up main_acc main_down"/>
    <route id="from_ramp" edges="on_ramp main_acc main_down"/>
    <flow id="mainline" type="background" route="mainline" begin="0" end="86400" period="exp(0.416667)" departLane="random" departSpeed="max"/>
    <flow id="from_ramp" type="background" route="from_ramp" begin="0" end="86400" period="exp(0.125000)" departLane="0" departSpeed="max"/>
</routes>
