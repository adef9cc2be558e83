<?xml version="1.0" encoding="UTF-8"?>
<!-- urban_intersection demand at scale 1: 400 veh/h per approach (20 % right, 60 % straight, 20 % left); the scale option of sumo multiplies it. -->
<routes xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/routes_file.xsd">
    <vTypeDistribution id="background">
        <vType id="car" probability="0.84" vClass="passenger" length="4.5" width="1.8" height="1.5" minGap="2.5" minGapLat="1.0" maxSpeed="50" accel="2.6" decel="4.5" emergencyDecel="9" sigma="0.5" tau="1.0" speedFactor="normc(1.0,0.1,0.7,1.3)" color="0.8,0.8,0.8"/>
        <vType id="truck" probability="0.04" vClass="truck" length="16.5" width="2.55" height="4.0" minGap="3.0" maxSpeed="25" accel="1.0" decel="4.0" emergencyDecel="7" sigma="0.4" tau="1.2" speedFactor="normc(1.0,0.05,0.9,1.1)" color="0.2,0.3,0.6"/>
        <vType id="bus" probability="0.06" vClass="bus" length="12.0" width="2.55" height="3.4" minGap="3.0" maxSpeed="27.78" accel="1.2" decel="4.0" emergencyDecel="7" sigma="0.4" tau="1.2" speedFactor="normc(1.0,0.05,0.9,1.1)" color="0.9,0.6,0.1"/>
        <vType id="motorcycle" probability="0.06" vClass="motorcycle" length="2.2" width="0.9" height="1.4" minGap="2.0" minGapLat="1.8" maxSpeed="50" accel="4.5" decel="7.0" emergencyDecel="10" sigma="0.5" tau="1.0" speedFactor="normc(1.05,0.1,0.8,1.4)" color="0.7,0.1,0.1"/>
    </vTypeDistribution>
    <route id="north_right" edges="north_in west_out"/>
    <route id="north_straight" edges="north_in south_out"/>
    <route id="north_left" edges="north_in east_out"/>
    <route id="east_right" edges="east_in north_out"/>
    <route id="east_straight" edges="east_in west_out"/>
    <route id="east_left" edges="east_in south_out"/>
    <route id="south_right" edges="south_in east_out"/>
    <route id="south_straight" edges="south_in north_out"/>
    <route id="south_left" edges="south_in west_out"/>
    <route id="west_right" edges="west_in south_out"/>
    <route id="west_straight" edges="west_in east_out"/>
    <route id="west_left" edges="west_in north_out"/>
    <flow id="north_right" type="background" route="north_right" begin="0" end="86400" period="exp(0.022222)" departLane="0" departSpeed="max"/>
    <flow id="north_straight" type="background" route="north_straight" begin="0" end="86400" period="exp(0.066667)" departLane="best" departSpeed="max"/>
    <flow id="north_left" type="background" route="north_left" begin="0" end="86400" period="exp(0.022222)" departLane="1" departSpeed="max"/>
    <flow id="east_right" type="background" route="east_right" begin="0" end="86400" period="exp(0.022222)" departLane="0" departSpeed="max"/>
    <flow id="east_straight" type="background" route="east_straight" begin="0" end="86400" period="exp(0.066667)" departLane="best" departSpeed="max"/>
    <flow id="east_left" type="background" route="east_left" begin="0" end="86400" period="exp(0.022222)" departLane="1" departSpeed="max"/>
    <flow id="south_right" type="background" route="south_right" begin="0" end="86400" period="exp(0.022222)" departLane="0" departSpeed="max"/>
    <flow id="south_straight" type="background" route="south_straight" begin="0" end="86400" period="exp(0.066667)" departLane="best" departSpeed="max"/>
    <flow id="south_left" type="background" route="south_left" begin="0" end="86400" period="exp(0.022222)" departLane="1" departSpeed="max"/>
    <flow id="west_right" type="background" route="west_right" begin="0" end="86400" period="exp(0.022222)" departLane="0" departSpeed="max"/>
    <flow id="west_straight" type="background" route="west_straight" begin="0" end="86400" period="exp(0.066667)" departLane="best" departSpeed="max"/>
    <flow id="west_left" type="background" route="west_left" begin="0" end="86400" period="exp(0.022222)" departLane="1" departSpeed="max"/>
</routes>
