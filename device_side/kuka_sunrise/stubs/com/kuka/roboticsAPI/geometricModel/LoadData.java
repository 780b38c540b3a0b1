package com.kuka.roboticsAPI.geometricModel;

/** Stub: a tool's load (kg, mm). */
public class LoadData {
    public void setMass(double kg) {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    public void setCenterOfMass(double x, double y, double z) {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }
}
