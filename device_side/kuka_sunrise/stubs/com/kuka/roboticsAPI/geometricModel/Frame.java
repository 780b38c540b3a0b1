package com.kuka.roboticsAPI.geometricModel;

/** Stub: a Cartesian frame (mm, rad: alpha = A about z, beta = B about y, gamma = C about x). */
public class Frame {
    public double getX() {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    public double getY() {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    public double getZ() {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    public double getAlphaRad() {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    public double getBetaRad() {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    public double getGammaRad() {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    public Frame setX(double v) {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    public Frame setY(double v) {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    public Frame setZ(double v) {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    public Frame setAlphaRad(double v) {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    public Frame setBetaRad(double v) {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    public Frame setGammaRad(double v) {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    /** KST: {@code aFrame.copyWithRedundancy()} of a servo runtime's destination; [verify] on a
     * frame from getCurrentCartesianPosition (the impedance servo uses it so). */
    public Frame copyWithRedundancy() {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }
}
