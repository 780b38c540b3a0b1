package com.kuka.roboticsAPI.geometricModel.math;

/** Stub: KST: {@code cforce.getForce().getX()}. */
public class Vector {
    public double getX() {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    public double getY() {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    public double getZ() {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }
}
