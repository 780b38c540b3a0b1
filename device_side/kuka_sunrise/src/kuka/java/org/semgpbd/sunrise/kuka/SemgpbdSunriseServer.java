package org.semgpbd.sunrise.kuka;

import org.semgpbd.sunrise.ProtocolServer;

import com.kuka.roboticsAPI.applicationModel.RoboticsAPIApplication;
import com.kuka.roboticsAPI.deviceModel.LBR;

/**
 * The Sunrise application: the semgpbd protocol server (KST commands + the {@code sg}
 * extensions) on port 30001 over the LBR. Install: device_side/kuka_sunrise/README.md.
 */
public class SemgpbdSunriseServer extends RoboticsAPIApplication {
    /** The server port (KST's). */
    public static final int PORT = ProtocolServer.DEFAULT_PORT;
    /** Mass of the tool at the flange (kg): the WSG 50 with its fingers [verify] on the scale. */
    public static final double TOOL_MASS_KG = 1.2;
    /** Its centre of mass in the flange frame (mm) [verify]. */
    public static final double[] TOOL_COM_MM = {0.0, 0.0, 60.0};

    private LBR lbr;
    private ProtocolServer server;

    @Override
    public void initialize() {
        lbr = getContext().getDeviceFromType(LBR.class);
    }

    @Override
    public void run() {
        LbrRobot robot = new LbrRobot(lbr, TOOL_MASS_KG, TOOL_COM_MM);
        server = new ProtocolServer(robot, PORT, null, new ProtocolServer.Listener() {
            public void command(String name, double[] values, String reply, ProtocolServer.Mode mode) {
                if (!name.equals("sgCi") && !name.equals("sgState")) {
                    getLogger().info(name + " -> " + reply + " (" + mode + ")");
                }
            }
        });
        try {
            server.start();
            getLogger().info("semgpbd Sunrise server listening on port " + PORT);
            server.runMainLoop();       // until the client sends end (or the application is stopped)
        } catch (java.io.IOException e) {
            getLogger().error("semgpbd Sunrise server could not listen on port " + PORT + ": " + e);
        } finally {
            server.stop();
        }
    }

    @Override
    public void dispose() {
        if (server != null) {
            server.stop();
        }
        super.dispose();
    }
}
